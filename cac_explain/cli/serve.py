"""`cac-explain serve [RUN_OR_FOLDER ...]`: the dashboard for runs, live while they train."""

from __future__ import annotations

import argparse
import ipaddress
import socket
import sys
from pathlib import Path

from cac_explain.cli._help import DefaultsHelpFormatter
from cac_explain.server.limits import DEFAULT_RENDER_CACHE_MB

# With no argument: the shipped demo runs, in checkpoints/ of the clone it runs in (the README's
# `make serve` runs from there); an installed tool elsewhere is told what to pass.
DEFAULT_RUNS = Path("checkpoints")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="open the dashboard (causal weights, stages, scene) for one or more runs",
        description="Serve the dashboard for run directories, or folders scanned for runs. "
        "Runs still being trained update live. API docs at /docs.",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument(
        "runs",
        nargs="*",
        type=Path,
        metavar="RUN_OR_FOLDER",
        help=f"run directories, or folders to watch for runs (an empty one is fine: runs that "
        f"start training there appear live); default: ./{DEFAULT_RUNS}, the shipped runs of a "
        "clone",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on")
    parser.add_argument("--port", type=int, default=8000, help="port (0: any free one)")
    parser.add_argument("--open", action="store_true", help="open the page in a web browser")
    parser.add_argument(
        "--no-warm-cache",
        dest="warm_cache",
        action="store_false",
        help="do not render a few checkpoints of runs with nothing rendered in the background "
        "at start (by default, those at the detected stage changes, the last and the first)",
    )
    parser.add_argument(
        "--render-helpers",
        type=_non_negative,
        default=None,
        metavar="N",
        help="processes that draw a share of each scene render's frames beside the server "
        "(default: one per core beyond the first, at most 3; 0: none)",
    )
    parser.add_argument(
        "--render-cache-mb",
        type=_megabytes,
        default=DEFAULT_RENDER_CACHE_MB,
        metavar="MB",
        help="megabytes of rendered scene frames each run may hold; past it the oldest renders "
        "are deleted, their recorded episodes kept (the default holds about a dozen "
        "checkpoints; 0: no limit)",
    )
    parser.add_argument(
        "--page",
        type=Path,
        default=None,
        metavar="DIR",
        help="serve the dashboard's page from DIR (its index.html and modules) instead of the "
        "installed one: a copy of the page with cards of your own (docs/extending.md)",
    )
    parser.set_defaults(handler=run)


def _megabytes(text: str) -> float:
    value = float(text)
    if not 0 <= value < float("inf"):  # NaN too
        raise argparse.ArgumentTypeError(f"must be a number of megabytes >= 0, got {text}")
    return value


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _error(message: str) -> int:
    print(f"cac-explain serve: {message}", file=sys.stderr)
    return 2


def _listening_socket(host: str, port: int) -> socket.socket:
    """Bound here rather than in uvicorn so the real port (for --port 0) is known up front."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    # Accepted connections inherit this. Without it, on a keep-alive connection a response's
    # headers and body (two writes) wait out the client's delayed ACK: 40 ms per request.
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    try:
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    return sock


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def run(args: argparse.Namespace) -> int:
    from cac_explain.runs import find_runs

    if not args.runs:
        if not DEFAULT_RUNS.is_dir() or not find_runs(DEFAULT_RUNS):
            return _error(
                f"no runs given and no shipped runs in ./{DEFAULT_RUNS}; pass a run directory "
                "or a folder to watch: cac-explain serve RUN_OR_FOLDER"
            )
    for source in args.runs:
        if not source.is_dir():
            return _error(f"{source} is not a directory")
        if not find_runs(source):
            print(f"watching {source}: no runs yet; they appear as they start", file=sys.stderr)
    sources = args.runs or [DEFAULT_RUNS]
    if args.page is not None and not (args.page / "index.html").is_file():
        return _error(f"{args.page} holds no index.html: --page takes a copy of the page's folder")

    try:
        sock = _listening_socket(args.host, args.port)
    except OSError as error:
        return _error(f"cannot listen on {args.host}:{args.port}: {error.strerror or error}")

    import uvicorn

    from cac_explain.server import create_app

    port = sock.getsockname()[1]
    shown_host = f"[{args.host}]" if ":" in args.host else args.host
    url = f"http://{shown_host}:{port}/"

    class Server(uvicorn.Server):
        async def startup(self, sockets: list[socket.socket] | None = None) -> None:
            await super().startup(sockets)
            if self.started:  # runs are open and the socket accepts: now the address is true
                print(f"cac-explain serve: {url} (API docs: {url}docs)", flush=True)
                if args.open:
                    import webbrowser

                    webbrowser.open(url)

    if not _is_loopback(args.host):
        print(f"warning: listening on {args.host}: others on the network can see these runs")
    # Open event streams would hold shutdown forever; after a second uvicorn cancels them.
    config = uvicorn.Config(
        create_app(
            sources,
            warm_cache=args.warm_cache,
            render_helpers=args.render_helpers,
            render_cache_mb=args.render_cache_mb or None,
            page=args.page,
        ),
        log_level="warning",
        timeout_graceful_shutdown=1,
    )
    Server(config).run(sockets=[sock])
    return 0
