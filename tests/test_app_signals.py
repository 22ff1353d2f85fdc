"""SIGTERM and Ctrl+C stop the inspector and everything it started (issue 17, class 5).

``hecmap-inspector`` runs as a real subprocess (``python -m app``) on a free port; a websocket
client uploads a small log so the upload parser process (and multiprocessing's resource tracker)
exist; then the server gets SIGTERM (``kill``, ``timeout``, systemd, docker) or SIGINT to its
whole process group (Ctrl+C in a terminal). It must exit 0, and none of its descendants may
outlive it. Also: a parser whose server died by ``kill -9`` dies with it (``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import asyncio
import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from conftest import ROOT

if str(ROOT) not in sys.path:  # the benchmarks package lives at the repository root
    sys.path.insert(0, str(ROOT))

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc"),
]


def _children() -> dict[int, list[int]]:
    """Parent pid -> child pids, for every live (non-zombie) process."""
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] != "Z":
            tree.setdefault(int(fields[1]), []).append(int(entry.name))
    return tree


def _descendants(pid: int) -> set[int]:
    tree, found, todo = _children(), set(), [pid]
    while todo:
        for child in tree.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


def _read_line(proc: subprocess.Popen[str], prefix: str, timeout: float) -> str:
    assert proc.stdout is not None
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if sel.select(timeout=0.5):
            line = proc.stdout.readline()
            if line.startswith(prefix):
                return line
            if not line and proc.poll() is not None:
                break
    raise AssertionError(f"no {prefix!r} line from the inspector (exit {proc.poll()})")


def _upload_through_a_client(port: int) -> None:
    """Connect as a browser would and upload a small point file (starts the parser process)."""
    from benchmarks.bench_soak import Client, _upload

    async def run() -> None:
        client = Client("signals", f"ws://127.0.0.1:{port}")
        await client.connect()
        try:
            for _ in range(200):
                uploads = [
                    u
                    for u, props in client.gui.items()
                    if str(props.get("label", "")).startswith("Upload log or scan")
                ]
                if uploads:
                    break
                await asyncio.sleep(0.1)
            assert uploads, "the upload button never arrived"
            await _upload(client, uploads[0], "pts.txt", b"".join(b"%d 1\n" % i for i in range(50)))
            for _ in range(300):
                if client.notifications:
                    break
                await asyncio.sleep(0.1)
        finally:
            await client.close()

    asyncio.run(run())


def _start(port: int) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "app", "room", "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: Ctrl+C is a SIGINT to the group
    )


def _wait_for_parser(pid: int, timeout: float = 30.0) -> set[int]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        kids = _descendants(pid)
        if len(kids) >= 2:  # the parser process and the resource tracker
            return kids
        time.sleep(0.1)
    raise AssertionError(f"the parser process never started (descendants {_descendants(pid)})")


@contextmanager
def _inspector_with_parser() -> Iterator[tuple[subprocess.Popen[str], set[int]]]:
    """A running inspector whose parser process exists: ``(process, its descendants)``; every
    process of it still alive on the way out is killed (they are all ours)."""
    from benchmarks._browser import free_port

    port = free_port()
    proc = _start(port)
    kids: set[int] = set()
    try:
        _read_line(proc, "hecmap inspector:", timeout=120)
        _upload_through_a_client(port)
        kids |= _wait_for_parser(proc.pid)
        yield proc, kids
    finally:
        for pid in [proc.pid, *kids]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        proc.wait(timeout=10)


def _gone(kids: set[int], within: float = 10.0) -> list[int]:
    """The processes of ``kids`` still alive after ``within`` seconds."""
    end = time.monotonic() + within
    while time.monotonic() < end and any(_alive(k) for k in kids):
        time.sleep(0.1)
    return sorted(k for k in kids if _alive(k))


@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT to the group"])
def test_signal_stops_the_inspector_and_all_its_processes(how: str) -> None:
    with _inspector_with_parser() as (proc, kids):
        if how == "SIGTERM":
            proc.send_signal(signal.SIGTERM)
        else:
            os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=30)
        _, err = proc.communicate(timeout=5)
        assert code == 0, err
        assert "Traceback" not in err, err
        assert not _gone(kids), f"orphans after {how}"


def test_parser_dies_with_a_killed_server() -> None:
    """``kill -9`` leaves no time for cleanup: the kernel's parent-death signal does it."""
    with _inspector_with_parser() as (proc, kids):
        proc.kill()
        proc.wait(timeout=10)
        assert not _gone(kids), "orphans after kill -9"
