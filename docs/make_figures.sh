#!/usr/bin/env bash
# Regenerate the README's pictures (docs/*.svg) with the hecmap command alone.
#
#   bash docs/make_figures.sh [DATA]      # DATA: the real logs folder (default ../shared/data)
#
# room.svg       the bundled room after 100 epochs: sonar points, 0.9-confidence ellipses
# room_plan.svg  the same map with its C-space path polygons at p = 0.9 and a planned path
# intel.svg      the intel-lab laser log with emulated 16-transducer sonar, trained the same way
set -euo pipefail
cd "$(dirname "$0")/.."
DATA="${1:-../shared/data}"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

hecmap train room --out "$WORK/room.map" --seed 0 --quiet
hecmap render "$WORK/room.map" --log room --walls room --confidence 0.9 \
    --title "Bundled room: sonar points and HEC nodes (0.9 confidence)" --svg docs/room.svg
hecmap render "$WORK/room.map" --log room --walls room --confidence 0.9 \
    --plan 1.2,1.2:6.6,4.9 --robot-radius 0.15 --svg docs/room_plan.svg

INTEL="$DATA/intel-lab/intel-corrected.log"
if [[ -f "$INTEL" ]]; then
    hecmap convert "$INTEL" --to-sonar --out "$WORK/intel-sonar.log"
    hecmap train "$WORK/intel-sonar.log" --out "$WORK/intel.map" --seed 0 --quiet
    hecmap render "$WORK/intel.map" --log "$WORK/intel-sonar.log" --width 900 \
        --title "intel-lab, emulated 16-transducer sonar: HEC nodes (0.9 confidence)" \
        --svg docs/intel.svg
else
    echo "skipping docs/intel.svg: $INTEL not found" >&2
fi
ls -l docs/*.svg
