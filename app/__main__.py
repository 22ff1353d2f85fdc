"""``hecmap-inspector [LOG_OR_BUNDLED_NAME] [--map MAP] [--host 127.0.0.1] [--port 8080]``."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hecmap-inspector",
        description=(
            "Open the hecmap inspector in your browser: watch the HEC network learn a map from "
            "sonar, slide the confidence, plan paths, localize a dropped robot, upload scans."
        ),
        epilog=(
            "examples:\n"
            "  hecmap-inspector                      # the bundled room\n"
            "  hecmap-inspector floor --port 8081\n"
            "  hecmap-inspector ../shared/data/intel-lab/intel-corrected.log\n"
            "  hecmap-inspector room --map room.map"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "source",
        nargs="?",
        default="room",
        help="a bundled environment (room, floor) or any log hecmap reads (default: room)",
    )
    p.add_argument("--map", dest="map_path", default=None, help="start from a saved map file")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1: this machine only)",
    )
    p.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    p.add_argument(
        "--raw-laser",
        action="store_true",
        help="keep a laser log's beams as they are instead of emulating a 16-sonar ring",
    )
    return p


def _stop(signum: int, frame: object) -> None:
    """SIGTERM (``kill``, ``timeout``, systemd, docker) stops the inspector as Ctrl+C does."""
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not 0 < args.port < 65536:
        print(f"hecmap-inspector: error: bad port {args.port} (1..65535)", file=sys.stderr)
        return 2
    if args.host not in LOOPBACK:
        print(
            f"hecmap-inspector: WARNING: listening on {args.host}: anyone who can reach this "
            f"port can control the inspector (train, upload files, download the map). "
            f"Use --host 127.0.0.1 to keep it on this machine.",
            file=sys.stderr,
        )
    from hecmap.errors import USER_ERRORS, shown

    # Both signals unwind through app.close(), which stops the worker, the upload parser process
    # and the server; multiprocessing's resource tracker then exits with its last client.
    previous = signal.signal(signal.SIGTERM, _stop), signal.getsignal(signal.SIGINT)
    try:
        return _serve(args)
    except USER_ERRORS as exc:
        print(f"hecmap-inspector: error: {shown(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # stopped while loading (the Inspector closed itself)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous[0])
        signal.signal(signal.SIGINT, previous[1])


def _serve(args: argparse.Namespace) -> int:
    """Start the inspector and serve until Ctrl+C or SIGTERM; then close it, whatever comes."""
    from app.server import Inspector

    app = Inspector(
        args.source, args.map_path, host=args.host, port=args.port, emulate=not args.raw_laser
    )
    print(f"hecmap inspector: {app.url}  (Ctrl+C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second signal must not cut close()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        app.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
