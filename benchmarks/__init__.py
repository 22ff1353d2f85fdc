"""hecmap's benchmark suite: ``python -m benchmarks [--quick] [--json OUT] [--data DIR]``."""
