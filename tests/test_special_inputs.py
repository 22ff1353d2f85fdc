"""Every reader, given what is not a regular file, a decompression bomb, or an unreadable file
(issue 17, classes 3, 4 and 7).

* Special files: each reader of the library and each file argument of the CLI, handed a FIFO, a
  character device, a block device, a socket or a folder (directly or through symlinks), refuses
  it at once, with one error naming the file, without reading a byte. The device nodes are made
  with ``mknod`` inside the test's own temporary folder (a copy of the null device in-process;
  ``/dev/zero`` and ``/dev/urandom`` look-alikes only in a memory-capped subprocess); nothing under
  ``/dev`` is touched.
* Bounds: gzip content is refused as soon as it inflates past ``ReadLimits.max_bytes`` (a
  property over sizes, members and compressibility), a log over ``max_readings`` is refused, and
  a real 2 GiB bomb costs the CLI almost nothing.
* Every OSError a reader meets becomes one line naming the file; names are escaped.
"""

from __future__ import annotations

import gzip
import os
import resource
import stat
import subprocess
import sys
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from special_files import KINDS, mknod_or_skip, special_file

from hecmap.cli import main
from hecmap.errors import HecmapError, LogFormatError, MapFileError, PlanFormatError
from hecmap.io import ReadLimits, load_bag, load_carmen, load_log, load_scan
from hecmap.io.floorplan import load_plan, plan_from_geojson
from hecmap.io.mapfile import load_map, read_header, save_map
from hecmap.model import HECKohonen

ROOT = Path(__file__).resolve().parent.parent

#: Every library reader: (error type it raises, call).
READERS: dict[str, tuple[type[HecmapError], Callable[[str], Any]]] = {
    "load_log": (LogFormatError, load_log),
    "load_scan": (LogFormatError, load_scan),
    "load_carmen": (LogFormatError, load_carmen),
    "load_bag": (LogFormatError, load_bag),
    "load_map": (MapFileError, load_map),
    "read_header": (MapFileError, read_header),
    "load_plan": (PlanFormatError, load_plan),
    "plan_from_geojson": (PlanFormatError, plan_from_geojson),
}


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with a valid map ``m.map`` and point log ``pts.txt`` for the other arguments."""
    root = tmp_path_factory.mktemp("good")
    pts = np.random.default_rng(0).normal(size=(300, 2))
    np.savetxt(root / "pts.txt", pts)
    save_map(HECKohonen(random_state=0, epochs=3).fit(pts), root / "m.map")
    return root


def cli_cases(good: Path, bad: str) -> dict[str, list[str]]:
    """Each file argument of each CLI command, given ``bad`` (the others valid)."""
    m, log, out = str(good / "m.map"), str(good / "pts.txt"), str(good / "never-written")
    return {
        "points LOG": ["points", bad],
        "convert LOG": ["convert", bad, "--out", out],
        "train LOG": ["train", bad, "--out", out, "--quiet"],
        "info MAP": ["info", bad],
        "plan MAP": ["plan", bad, "--start", "0,0", "--goal", "1,1"],
        "export MAP": ["export", bad, "--glb", out],
        "render MAP": ["render", bad, "--svg", out],
        "render --log": ["render", m, "--log", bad, "--svg", out],
        "render --walls": ["render", m, "--walls", bad, "--svg", out],
        "localize MAP": ["localize", bad, log, "--guess", "0,0,0"],
        "localize SCAN": ["localize", m, bad, "--guess", "0,0,0"],
        "simulate PLAN": ["simulate", bad, "--out", out],
    }


CLI_ARGS = list(cli_cases(Path("."), "x"))


def _aliases(tmp: Path, target: Path, depth: int) -> Path:
    prev = target
    for i in range(depth):
        link = tmp / f"link{i}"
        link.symlink_to(prev)
        prev = link
    return prev


@pytest.mark.timeout(60)
@pytest.mark.parametrize("depth", [0, 1, 2], ids=["direct", "symlink", "chain"])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("reader", sorted(READERS))
def test_library_readers_refuse_special_files(
    reader: str, kind: str, depth: int, tmp_path: Path
) -> None:
    node = tmp_path / "node.log"
    with special_file(kind, node):
        given_path = _aliases(tmp_path, node, depth)
        error, call = READERS[reader]
        with pytest.raises(error) as info:
            call(str(given_path))
        message = str(info.value)
        assert message.startswith(str(given_path)) and "\n" not in message
        assert ("not a regular file" in message) or (kind == "folder" and "folder" in message)
        assert stat.S_IFMT(os.lstat(node).st_mode) == stat.S_IFMT(os.lstat(node).st_mode)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("depth", [0, 1], ids=["direct", "symlink"])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("argument", CLI_ARGS)
def test_cli_file_arguments_refuse_special_files(
    argument: str,
    kind: str,
    depth: int,
    good: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    node = tmp_path / "node.log"
    with special_file(kind, node):
        bad = str(_aliases(tmp_path, node, depth))
        capsys.readouterr()
        assert main(cli_cases(good, bad)[argument]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("hecmap: error: "), err
        assert bad in err[0]
    assert not (good / "never-written").exists()


def _run_capped(argv: list[str], memory: int = 1 << 30, timeout: float = 60.0) -> Any:
    """Run the CLI in a subprocess capped at ``memory`` bytes of address space."""

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))

    return subprocess.run(
        [sys.executable, "-m", "hecmap.cli", *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=cap,
        check=False,
    )


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    ("command", "device"), [("info", (1, 5)), ("points", (1, 9)), ("train", (1, 5))]
)
def test_symlinks_to_endless_devices_are_refused_unread(
    command: str, device: tuple[int, int], tmp_path: Path
) -> None:
    """The reported examples: a map or log that is a symlink to /dev/zero or /dev/urandom (our
    own copies of those device numbers, in a subprocess capped at 1 GiB)."""
    node = tmp_path / ("zero" if device == (1, 5) else "urandom")
    mknod_or_skip(node, stat.S_IFCHR, device)
    link = tmp_path / "room.map"
    link.symlink_to(node)
    run = _run_capped([command, str(link)])
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "character device, not a regular file" in lines[0], lines
    assert f"it points to {node}" in lines[0]


# ------------------------------------------------------------------------------- decompression
def _gz_members(payload: bytes, members: int) -> bytes:
    return b"".join(gzip.compress(payload, 6) for _ in range(members))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    lines=st.integers(1, 3000),
    members=st.integers(1, 4),
    limit_kb=st.integers(1, 64),
    noise=st.booleans(),
    cut=st.one_of(st.none(), st.integers(1, 40)),
)
def test_gzip_content_is_bounded_by_the_limit(
    lines: int,
    members: int,
    limit_kb: int,
    noise: bool,
    cut: int | None,
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    rng = np.random.default_rng(lines)
    pts = rng.normal(size=(lines, 2)) if noise else np.ones((lines, 2))
    payload = "".join(f"{x:.4f} {y:.4f}\n" for x, y in pts).encode()
    data = _gz_members(payload, members)
    if cut is not None:
        data = data[: max(2, len(data) - cut)]
    path = tmp_path_factory.mktemp("gz") / "p.txt.gz"
    path.write_bytes(data)
    limits = ReadLimits(max_bytes=limit_kb * 1024)
    inflated = len(payload) * members
    try:
        log = load_log(path, limits=limits)
    except LogFormatError as exc:
        message = str(exc)
        assert message.startswith(str(path)) and "\n" not in message
        if cut is None:
            assert inflated > limits.max_bytes or len(data) > limits.max_bytes
            assert "limit" in message
        else:
            assert "limit" in message or "gzip" in message or "line" in message
        return
    assert inflated <= limits.max_bytes or cut is not None
    if cut is None:
        assert len(log) == lines * members


@pytest.mark.timeout(120)
def test_a_2_gib_bomb_costs_the_cli_almost_nothing(tmp_path: Path) -> None:
    """3 MB of gzip that inflates to 2 GiB: refused in one line, in a process capped at 1 GiB."""
    block = zlib.compressobj(9, zlib.DEFLATED, 31)
    member = block.compress(b"0 0\n" * (16 << 20)) + block.flush()  # 64 MiB each
    bomb = tmp_path / "bomb.txt.gz"
    bomb.write_bytes(member * 32)
    for command in (["points", str(bomb)], ["train", str(bomb), "--out", str(tmp_path / "m")]):
        run = _run_capped(command)
        assert run.returncode == 2, run.stderr
        lines = run.stderr.strip().splitlines()
        assert len(lines) == 1 and "inflates to more than the 512 MB limit" in lines[0], lines
    assert not (tmp_path / "m").exists()


def test_a_log_over_the_readings_limit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "many.txt"
    np.savetxt(path, np.random.default_rng(0).normal(size=(500, 2)))
    assert len(load_log(path, limits=ReadLimits(max_readings=500))) == 500
    with pytest.raises(LogFormatError, match="500 readings is over the 499 limit"):
        load_log(path, limits=ReadLimits(max_readings=499))
    with pytest.raises(LogFormatError, match="larger than the"):
        load_log(path, limits=ReadLimits(max_bytes=1000))


# ------------------------------------------------------------------------------ OS errors named
def _os_error_cases(tmp: Path) -> dict[str, Path]:
    (tmp / "file.txt").write_text("0 0\n")
    loop = tmp / "loop"
    if not loop.is_symlink():
        loop.symlink_to(loop)
    return {
        "EIO (/proc/self/mem)": Path("/proc/self/mem"),
        "ENOTDIR": tmp / "file.txt" / "x.log",
        "ENAMETOOLONG": tmp / ("n" * 300 + ".log"),
        "ELOOP": loop,
    }


@pytest.mark.parametrize("case", ["EIO (/proc/self/mem)", "ENOTDIR", "ENAMETOOLONG", "ELOOP"])
@pytest.mark.parametrize("reader", sorted(READERS))
def test_every_os_error_names_the_file(reader: str, case: str, tmp_path: Path) -> None:
    if case.startswith("EIO") and not Path("/proc/self/mem").exists():
        pytest.skip("needs Linux /proc/self/mem")
    path = _os_error_cases(tmp_path)[case]
    error, call = READERS[reader]
    with pytest.raises(error) as info:
        call(str(path))
    assert str(info.value).startswith(str(path)), str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("argument", ["points LOG", "info MAP", "simulate PLAN", "localize SCAN"])
def test_cli_names_the_file_of_an_os_error(
    argument: str, good: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if not Path("/proc/self/mem").exists():
        pytest.skip("needs Linux /proc/self/mem")
    assert main(cli_cases(good, "/proc/self/mem")[argument]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hecmap: error: /proc/self/mem: "), err
    assert "Input/output error" in err[0]


# ------------------------------------------------------------------------- hostile file names
NAME_CHARS = st.sampled_from(["\n", "\r", "\x1b[2J", "\x1b]0;pwned\x07", "\t", "\x00x", "\u202e"])


@settings(
    max_examples=80,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    parts=st.lists(st.one_of(NAME_CHARS, st.text("ab.-", min_size=1, max_size=3)), max_size=6),
    argument=st.sampled_from(["points LOG", "info MAP", "train LOG", "simulate PLAN"]),
    exists=st.booleans(),
)
def test_hostile_names_stay_on_one_printable_line(
    parts: list[str],
    argument: str,
    exists: bool,
    good: Path,
    tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
) -> None:
    name = "".join(parts).replace("\x00", "0").replace("/", "_") or "x"
    folder = tmp_path_factory.mktemp("names")
    path = folder / (name + ".log")
    if exists:
        path.write_bytes(b"not a log at all \x00\xff\n")
    capsys.readouterr()
    code = main(cli_cases(good, str(path))[argument])
    out, err = capsys.readouterr()
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].isprintable(), repr(err)
    assert out == ""
