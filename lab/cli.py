"""`radt-lab`: the pipeline's commands (radt/cli) and the lab's own two, on one command line.

    radt-lab serve --env fetch                   # the interactive lab (viser web app)
    radt-lab replay recordings/session.rrd       # a recording played back in the lab's scene
    radt-lab collect | dataset | train | eval | baseline | table | repair | runs | sweep   # radt.cli

The pipeline's subcommands live beside the pipeline (radt/cli): this module adds serve and replay, the
two that need the lab, and nothing of the pipeline's.
"""

from __future__ import annotations

import sys

from radt import cli as pipeline
from radt.envs import DEFAULT_ENV, names


def serve_until_interrupted(server):
    """Block until Ctrl-C, then stop the server (a lab or a replay): the only foreground loop."""
    import time

    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return server


def check_listen(host: str, port: int) -> None:
    """--host/--port checked before any server starts (a port past 65535 or a host that is no address
    of this machine made the lab hang with a traceback in its server thread): a ValueError in one line."""
    import ipaddress
    import re
    import socket

    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"--port {port}: expected a TCP port in 1..65535 (e.g. 8080)")
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if re.fullmatch(r"[\d.]+", host):  # looks like IPv4, is not (999.1.1.1): never sent to a resolver
            raise ValueError(f"--host {host}: not an IPv4 address (four numbers 0-255, e.g. 127.0.0.1)") from None
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as e:
        raise ValueError(f"--host {host}: not an address or a name this machine resolves ({e})") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as probe:  # an address of another machine cannot be bound
        try:
            probe.bind((addr[0], 0))
        except OSError as e:
            raise ValueError(
                f"--host {host}: this machine cannot listen on it ({e.strerror}); use 127.0.0.1, "
                "or 0.0.0.0 for every interface"
            ) from None


def _serve(a):
    check_listen(a.host, a.port)
    from lab.app import serve

    serve_until_interrupted(
        serve(
            env=a.env,
            checkpoint=a.checkpoint,
            host=a.host,
            port=a.port,
            recordings_root=a.recordings,
            runs_interval=a.runs_interval,
        )
    )


def _replay(a):
    check_listen(a.host, a.port)
    from lab.replay import replay

    serve_until_interrupted(replay(a.file, host=a.host, port=a.port))


def build_parser():
    p, sub = pipeline.build_parser(description="RADT: the Reach-Avoid Decision Transformer, and its lab.")
    envs = names()
    s = sub.add_parser("serve", help="the interactive lab (viser web app)")
    s.add_argument("--env", choices=envs, default=DEFAULT_ENV)
    s.add_argument("--checkpoint", default=None)
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8080)
    s.add_argument("--recordings", default="recordings", help="runs and recordings root (the Runs panel)")
    s.add_argument("--runs-interval", type=float, default=3.0, help="seconds between Runs panel refreshes")
    s.set_defaults(fn=_serve)

    r = sub.add_parser("replay", help="play a .rrd or .mcap recording back in the lab's scene")
    r.add_argument("file")
    r.add_argument("--host", default="127.0.0.1")
    r.add_argument("--port", type=int, default=8081)
    r.set_defaults(fn=_replay)

    return p


def main(argv: list[str] | None = None) -> int:
    return pipeline.main(argv, parser=build_parser())


if __name__ == "__main__":
    sys.exit(main())
