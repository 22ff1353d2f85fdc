"""Every writer of the CLI, pointed at a special file or at its own input (issue 17, class 1).

The seven writers (train, convert, simulate, render, export --glb, export --geojson,
plan --geojson) run in-process through :func:`hecmap.cli.main` against every kind of existing
target: a character device is written to directly and stays a device; a folder, FIFO, socket or
block device is refused with one line and left as it was; a symlink is followed (the file it
points to is rewritten, the link stays a link). Device nodes are made with ``mknod`` inside the
test's own temporary folder (the test skips with the reason where that is not permitted); nothing
under ``/dev`` is touched. The self-input check is a property: however the input is spelled
(absolute, ``./``, ``..``, symlink chains, hard links), naming it as an output is refused and the
input's bytes are unchanged.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from special_files import KINDS, special_file

from hecmap.cli import main
from hecmap.io import save_log
from hecmap.log import points_log

Argv = Callable[[Path, str], list[str]]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with a small point log ``pts.txt`` and a map ``m.map`` trained on it."""
    root = tmp_path_factory.mktemp("inputs")
    rng = np.random.default_rng(0)
    pts = np.concatenate(
        [rng.normal((0, 0), (1.0, 0.05), (150, 2)), rng.normal((0, 3), (0.05, 1.0), (150, 2))]
    )
    np.savetxt(root / "pts.txt", pts)
    save_log(points_log(pts, "pts"), root / "pts.log")
    argv = ["train", str(root / "pts.txt"), "--out", str(root / "m.map"), "--epochs", "3"]
    assert main([*argv, "--quiet", "--holdout", "0"]) == 0
    return root


#: Each writer as argv from (inputs folder, output path); the input it reads is the first path.
WRITERS: dict[str, Argv] = {
    "train": lambda d, out: [
        "train", str(d / "pts.txt"), "--out", out, "--epochs", "2", "--quiet", "--holdout", "0"
    ],
    "convert": lambda d, out: ["convert", str(d / "pts.log"), "--out", out],
    "simulate": lambda d, out: ["simulate", "room", "--spacing", "2.0", "--out", out],
    "render": lambda d, out: ["render", str(d / "m.map"), "--svg", out],
    "export-glb": lambda d, out: ["export", str(d / "m.map"), "--glb", out],
    "export-geojson": lambda d, out: ["export", str(d / "m.map"), "--geojson", out],
    "plan-geojson": lambda d, out: [
        "plan", str(d / "m.map"), "--start=-3,-3", "--goal", "3,6", "--geojson", out
    ],
    "export-nav2": lambda d, out: [
        "export", str(d / "m.map"), "--nav2", out, "--log", str(d / "pts.txt")
    ],
    "export-mcap": lambda d, out: [
        "export", str(d / "m.map"), "--mcap", out, "--log", str(d / "pts.txt")
    ],
}  # fmt: skip
#: The suffix a writer's output needs (Nav2 writes OUT.yaml and OUT.pgm beside it).
SUFFIX = {"export-nav2": ".yaml", "export-mcap": ".mcap"}
#: Writers that add a file beside a target they write through (the Nav2 image).
BESIDE = {"export-nav2"}
#: The input each writer reads (simulate reads a bundled plan: it is checked in its own test).
READS = {
    "train": "pts.txt",
    "convert": "pts.log",
    "render": "m.map",
    "export-glb": "m.map",
    "export-geojson": "m.map",
    "plan-geojson": "m.map",
    "export-nav2": "m.map",  # copied as m.yaml, the only name --nav2 takes
    "export-mcap": "m.map",  # copied as m.mcap
}


def _kind(path: Path) -> str:
    mode = os.lstat(path).st_mode
    for test, name in (
        (stat.S_ISLNK, "link"),
        (stat.S_ISCHR, "char"),
        (stat.S_ISBLK, "block"),
        (stat.S_ISFIFO, "fifo"),
        (stat.S_ISSOCK, "socket"),
        (stat.S_ISDIR, "folder"),
        (stat.S_ISREG, "file"),
    ):
        if test(mode):
            return name
    return "other"


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("hecmap: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("via_link", [False, True], ids=["direct", "symlink"])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_writer_against_special_target(
    writer: str,
    kind: str,
    via_link: bool,
    inputs: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    suffix = SUFFIX.get(writer, "")
    node = tmp_path / f"node{suffix}"
    out = tmp_path / f"out{suffix}" if via_link else node
    if via_link:
        out.symlink_to(node)
    with special_file(kind, node):
        capsys.readouterr()
        code = main(WRITERS[writer](inputs, str(out)))
        captured = capsys.readouterr()
    assert _kind(node) == kind  # never renamed over, never replaced
    if via_link:
        assert _kind(out) == "link"
    if kind == "char":
        assert code in (0, 1), captured.err  # written through (plan exits 1 with no path)
        assert "error" not in captured.err
    else:
        assert code == 2
        line = _one_error_line(captured.err)
        assert str(out) in line
        assert "not a regular file" in line or "folder" in line
    expected = {node.name, out.name}
    if kind == "char" and writer in BESIDE:  # written through: the Nav2 image beside the YAML
        expected.add(out.with_suffix(".pgm").name)
    assert {p.name for p in tmp_path.iterdir()} == expected  # no temporary files left


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_symlink_target_is_written_through(
    writer: str, inputs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sfx = SUFFIX.get(writer, ".out")
    real = tmp_path / "sub" / f"real{sfx}"
    real.parent.mkdir()
    real.write_bytes(b"old")
    link = tmp_path / f"link{sfx}"
    link.symlink_to(Path("sub") / real.name)  # relative, as users make them
    assert main(WRITERS[writer](inputs, str(link))) in (0, 1), capsys.readouterr().err
    assert link.is_symlink() and os.readlink(link) == str(Path("sub") / real.name)
    assert real.read_bytes() not in (b"", b"old")
    assert sorted(p.name for p in real.parent.iterdir()) == [real.name]  # temp file renamed


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_dangling_symlink_creates_its_target(
    writer: str, inputs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sfx = SUFFIX.get(writer, ".out")
    link = tmp_path / f"link{sfx}"
    link.symlink_to(tmp_path / f"new{sfx}")
    assert main(WRITERS[writer](inputs, str(link))) in (0, 1), capsys.readouterr().err
    assert link.is_symlink() and (tmp_path / f"new{sfx}").stat().st_size > 0


# -------------------------------------------------------------------- writing onto the input
#: Ways to spell a path to the same file; each takes (folder, file name) and returns the spelling.
SPELLINGS: dict[str, Callable[[Path, Path], str]] = {
    "absolute": lambda tmp, f: str(f.resolve()),
    "dot-slash": lambda tmp, f: os.path.join(str(f.parent), ".", f.name),
    "dot-dot": lambda tmp, f: os.path.join(str(f.parent), "x", "..", f.name),
    "double-slash": lambda tmp, f: str(f.parent) + "//" + f.name,
}


def _alias(tmp: Path, target: Path, how: str, n: int) -> str:
    """A new name for ``target`` (with its suffix): a symlink chain of length ``n`` or a hard
    link."""
    if how == "hardlink":
        alias = tmp / f"hard{n}{target.suffix}"
        os.link(target, alias)
        return str(alias)
    prev = target
    for i in range(n):
        link = tmp / f"chain{n}_{i}{target.suffix}"
        link.symlink_to(prev)
        prev = link
    return str(prev)


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    writer=st.sampled_from(sorted(READS)),
    how=st.sampled_from(["spelling", "symlink", "hardlink"]),
    spelling=st.sampled_from(sorted(SPELLINGS)),
    depth=st.integers(1, 4),
)
def test_writer_refuses_its_own_input(
    writer: str,
    how: str,
    spelling: str,
    depth: int,
    inputs: Path,
    tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
) -> None:
    tmp = tmp_path_factory.mktemp("self")
    (tmp / "x").mkdir()
    source = inputs / READS[writer]
    victim = tmp / (source.stem + SUFFIX.get(writer, source.suffix))
    victim.write_bytes(source.read_bytes())
    before = victim.read_bytes()
    if how == "spelling":
        out = SPELLINGS[spelling](tmp, victim)
    else:
        out = _alias(tmp, victim, how, depth)
    argv = WRITERS[writer](tmp if writer in ("train", "convert") else inputs, out)
    argv = [str(victim) if a == str(source) else a for a in argv]  # read the victim copy
    if writer not in ("train", "convert"):
        argv[1] = str(victim)
    capsys.readouterr()
    assert main(argv) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "same file as the input" in line
    assert victim.read_bytes() == before
    assert not victim.is_symlink()


def test_train_default_output_onto_its_input_is_refused(
    tmp_path: Path,
    inputs: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``hecmap train x.map`` (a point file named like a map) would write x.map over itself."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.map").write_bytes((inputs / "pts.txt").read_bytes())
    assert main(["train", "x.map", "--quiet"]) == 2
    assert "same file as the input" in _one_error_line(capsys.readouterr().err)


def test_bundled_input_is_protected(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A bundled name is an input too: writing its file is refused."""
    from hecmap.data import bundled, bundled_plan

    log = bundled().get("room")
    plan = bundled_plan("room")
    if log is None or plan is None:
        pytest.skip("bundled room environment not installed")
    before = (log.read_bytes(), plan.read_bytes())
    assert main(["convert", "room", "--out", str(log)]) == 2
    assert "same file as the input" in _one_error_line(capsys.readouterr().err)
    assert main(["simulate", "room", "--out", str(plan)]) == 2
    assert "same file as the input" in _one_error_line(capsys.readouterr().err)
    assert (log.read_bytes(), plan.read_bytes()) == before


def test_two_outputs_on_one_file_are_refused(
    inputs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "both")
    assert main(["export", str(inputs / "m.map"), "--glb", out, "--geojson", out]) == 2
    assert "same file as the output --glb" in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "both").exists()
