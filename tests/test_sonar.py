"""Tests of hecmap.sonar: the emulated ring against a brute-force reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import shared_file
from fakes import scan_log

from hecmap.io import load_log
from hecmap.log import SonarLog
from hecmap.sonar import emulate_sonar, ring_bearings


def test_emulate_sonar_takes_nearest_return_in_each_cone() -> None:
    bearings = np.radians(np.arange(360) - 180.0)  # a full 360 deg laser, 1 deg apart
    ranges = np.full(360, 5.0)
    ranges[180 + 10] = 2.0  # 10 deg left: inside transducer 0's 25 deg cone
    ranges[180 + 13] = 1.0  # 13 deg: outside it (half width 12.5), inside transducer 1's
    ranges[180 - 90] = 90.0  # no return at -90 deg
    sonar = emulate_sonar(scan_log(ranges, bearings, beam_deg=0.0, max_range=40.0), max_range=6.0)
    assert (sonar.kind, len(sonar), sonar.max_range) == ("sonar", 16, 6.0)
    np.testing.assert_allclose(sonar.bearing, ring_bearings(16))
    by_k = dict(zip(sonar.transducer.tolist(), sonar.range.tolist(), strict=True))
    assert by_k[0] == pytest.approx(2.0) and by_k[1] == pytest.approx(1.0)
    assert by_k[12] == pytest.approx(5.0) and by_k[8] == pytest.approx(5.0)
    assert sonar.beam_width == pytest.approx(math.radians(25))


def test_emulate_sonar_no_return_and_uncovered_cones() -> None:
    bearings = np.radians(np.arange(181) - 90.0)  # front half only
    ranges = np.full(181, 50.0)  # nothing within range
    sonar = emulate_sonar(scan_log(ranges, bearings, beam_deg=0.0, max_range=40.0), max_range=6.0)
    assert sorted(sonar.transducer.tolist()) == [0, 1, 2, 3, 4, 12, 13, 14, 15]
    np.testing.assert_array_equal(sonar.range, 6.0)
    assert len(sonar.points()) == 0


def brute_force_emulation(log: SonarLog, transducers: int, width_deg: float, limit: float):
    out = {}
    half = math.radians(width_deg) / 2
    for s in np.unique(log.scan):
        sel = log.scan == s
        for k in range(transducers):
            beta = 2 * math.pi * k / transducers
            best, seen = math.inf, False
            for r, b, (ox, oy) in zip(
                log.range[sel], log.bearing[sel], log.offset[sel], strict=True
            ):
                valid = log.min_range < r < log.max_range and r < limit
                ex, ey = (ox + r * math.cos(b), oy + r * math.sin(b)) if valid else (0, 0)
                d = math.atan2(ey, ex) if valid else b
                if abs((d - beta + math.pi) % (2 * math.pi) - math.pi) <= half:
                    seen = True
                    if valid and math.hypot(ex, ey) < limit:
                        best = min(best, math.hypot(ex, ey))
            if seen:
                out[(int(s), k)] = best if best < math.inf else limit
    return out


@pytest.mark.parametrize(("transducers", "width"), [(16, 25.0), (8, 60.0), (5, 10.0)])
def test_emulate_sonar_matches_brute_force(transducers: int, width: float) -> None:
    rng = np.random.default_rng(transducers)
    n = 240
    log = SonarLog(
        time=np.repeat(np.arange(6.0), 40),
        scan=np.repeat(np.arange(6), 40),
        transducer=np.tile(np.arange(40), 6),
        pose=rng.normal(size=(n, 3)),
        range=np.where(rng.random(n) < 0.2, 99.0, rng.uniform(0.0, 8.0, n)),
        bearing=rng.uniform(-math.pi, math.pi, n),
        offset=rng.normal(scale=0.1, size=(n, 2)),
        max_range=40.0,
        kind="laser",
    )
    sonar = emulate_sonar(log, transducers, width, max_range=6.0, chunk=50)
    got = {
        (int(s), int(k)): r
        for s, k, r in zip(sonar.scan, sonar.transducer, sonar.range, strict=True)
    }
    want = brute_force_emulation(log, transducers, width, 6.0)
    assert got.keys() == want.keys()
    for key, value in want.items():
        assert got[key] == pytest.approx(value, abs=1e-12)


def test_emulate_sonar_rejects_bad_parameters() -> None:
    log = scan_log(np.ones(3), np.zeros(3), beam_deg=0.0, max_range=40.0)
    for kwargs in ({"transducers": 0}, {"beam_width_deg": 0.0}, {"max_range": -1.0}):
        (name,) = kwargs
        with pytest.raises(ValueError, match=rf"^{name} must be"):
            emulate_sonar(log, **kwargs)


def test_emulated_intel_lab_is_a_sonar_ring() -> None:
    sonar = emulate_sonar(load_log(shared_file("intel-lab/intel-corrected.log")), max_range=6.0)
    assert sonar.n_scans == 910 and sonar.kind == "sonar"
    assert set(np.unique(sonar.transducer).tolist()) == {0, 1, 2, 3, 4, 12, 13, 14, 15}
    assert len(sonar) == 910 * 9
    assert 0.9 * len(sonar) < len(sonar.points()) <= len(sonar)
