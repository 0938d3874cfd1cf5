"""``vehid explore [--port P] [--no-browser]``: the command-line hook (argparse only; the web
stack is imported when the command runs)."""

from __future__ import annotations

import argparse

__all__ = ["explore_args", "explore_run"]


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an integer port in 0-65535 (0: a free one), got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(
            f"expected an integer port in 0-65535 (0: a free one), got {value}")
    return value


def explore_args(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``vehid explore``."""
    p.add_argument("--port", type=_port, default=5006, metavar="P",
                   help="TCP port on 127.0.0.1 (default 5006; 0 picks a free one)")
    p.add_argument("--no-browser", action="store_true",
                   help="only print the URL, do not open a browser")


def explore_run(args: argparse.Namespace) -> int:
    """Serve the explorer on 127.0.0.1 until Ctrl-C."""
    from .app import HOST, serve

    try:
        serve(args.port, open_browser=not args.no_browser)
    except OSError as exc:
        raise OSError(f"cannot serve on {HOST}:{args.port}: {exc.strerror or exc}") from None
    return 0
