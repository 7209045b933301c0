"""``uotcs-lab``'s command line, checked: a bad value exits with status 2 and one line.

Apart from ``app.main`` (the running lab) so that a worker process of ``--workers``
(``app.worker_process``) parses the same command line with the same checks.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

__all__ = ["parse_args", "DEFAULT_MAX_SESSIONS", "LIGHTINGS", "LIGHTING_ENV", "LESSONS_ENV"]

# What the 2-core development machine sustains at the 30 Hz scene target, in real time
# (`python benchmarks/bench_lab.py --sessions N`, 2026-12-16): 30 tabs got 30.4-36.0 Hz over
# three runs at load 0.6-1.3 but 18.8-22.2 Hz over five later the same day (load 1.3-2.6),
# where 25 tabs still got 31.4-32.5 Hz; 35 tabs 20 Hz, 40 tabs 6 Hz. So 25, what held in both
# states. A tab beyond it waits in the queue; an instructor with a faster machine raises it.
# Per worker process: `--workers 2` defaults to 50 (60 tabs got 29.4-36.1 Hz over eight runs in two
# workers, seven of them >= 32.8, `bench_lab.py --sessions 60 --workers 2`; 50 keeps a margin).
DEFAULT_MAX_SESSIONS = 25


class _Parser(argparse.ArgumentParser):
    """Errors in one line (no usage block), exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


LIGHTINGS = ("full", "plain")  # uotcs-lab --lighting
LIGHTING_ENV = "UOTCS_LAB_LIGHTING"  # the default of --lighting when set
LESSONS_ENV = "UOTCS_LAB_LESSONS"  # the default of --lessons when set (a course's shared folder)


def parse_args(argv=None) -> argparse.Namespace:
    """The command line, checked: a bad value exits with status 2 and one line on stderr
    naming the option, the value and what is allowed."""
    from uotcs_core.cli_checks import number  # the uotcs command's own checks (no numpy: cheap)

    p = _Parser(prog="uotcs-lab", description="Browser lab for the UOTCS 3-DOF helicopter.")
    p.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default 127.0.0.1; 0.0.0.0 opens the lab to the network)"
    )
    p.add_argument(
        "--port",
        type=number(0, 65535, "(0 = any free port)", integer=True),
        default=8080,
        help="port (default 8080; if taken, the next free one is used and printed)",
    )
    p.add_argument(
        "--max-sessions",
        type=number(1, 500, "", integer=True),
        default=None,
        metavar="N",
        help=f"concurrent tabs with a simulation (default {DEFAULT_MAX_SESSIONS} per worker process, "
        "what one core serves at 30 Hz); later tabs wait in a queue and start by themselves",
    )
    from .server.workers import MAX_WORKERS  # stdlib imports only

    from .server.connections import (
        CONNECTIONS_PER_PLACE,
        DEFAULT_CONNECTIONS_FLOOR,
        MAX_CONNECTIONS_PER_ADDRESS,
        MIN_CONNECTIONS_PER_ADDRESS,
    )

    p.add_argument(
        "--max-sessions-per-address",
        type=number(1, 500, "", integer=True),
        default=None,
        metavar="N",
        help="simulation places the tabs of one network address may hold together (default: all of "
        "--max-sessions); its further tabs wait as in a full lab while other addresses' tabs go "
        "ahead. Lower it only when every student has an address of their own: behind a NAT, a "
        "reverse proxy or JupyterHub (whose proxy connects from 127.0.0.1) the whole class is one "
        "address",
    )
    p.add_argument(
        "--max-connections-per-address",
        type=number(MIN_CONNECTIONS_PER_ADDRESS, MAX_CONNECTIONS_PER_ADDRESS, "", integer=True),
        default=None,
        metavar="N",
        help=f"open connections one network address may have at once (default {CONNECTIONS_PER_PLACE} "
        f"per place of --max-sessions, at least {DEFAULT_CONNECTIONS_FLOOR}: a tab's websocket, its "
        "page, a reload, a queued tab); one "
        "more is answered 503 and closed, so that one machine cannot use up the lab's file "
        "descriptors. A class behind one NAT or proxy is one address: the default fits it",
    )
    p.add_argument(
        "--workers",
        type=number(1, MAX_WORKERS, "", integer=True),
        default=1,
        metavar="N",
        help="lab processes behind the one port (default 1). One process uses about one core: "
        "for a classroom give one per core, e.g. --workers 2 on a 2-core laptop (app.workers)",
    )
    p.add_argument(
        "--lessons",
        metavar="DIR",
        type=Path,
        # On a hub every student's lab starts with a fixed command line: the course's shared
        # folder comes from the environment the spawner sets (docs/jupyterhub.md).
        default=Path(os.environ[LESSONS_ENV]) if os.environ.get(LESSONS_ENV) else None,
        help="a folder of your own lesson files (NAME.toml): the picker offers them and "
        f"--lesson NAME looks there (default: ${LESSONS_ENV} if set, else the lessons shipped with the lab)",
    )
    p.add_argument(
        "--lesson",
        metavar="NAME",
        help="start every session from this lesson (NAME in the lesson folder, or a path to a .toml file)",
    )
    p.add_argument(
        "--instructor-token",
        metavar="TOKEN",
        help="the token that unlocks the instructor tools (default: a fresh random one, printed)",
    )
    p.add_argument(
        "--controller",
        metavar="FILE.py:ClassName",
        help="your own controller class, offered as the kind 'own: ClassName' (loaded again when the "
        "file changes). The operator's flag only: a lab never runs code sent from a browser",
    )
    # hardening: pages of other origins may open sessions only when named here
    p.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="also accept websockets from pages at ORIGIN (scheme://host[:port]; repeatable); by "
        "default only the lab's own page may open a session",
    )
    p.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME[:PORT]",
        help="also answer requests that name the lab NAME (their Host header; repeatable): a reverse "
        "proxy's public name, or an address a NAT forwards here. By default the lab answers to "
        "localhost, 127.0.0.1, [::1], --host (with 0.0.0.0 this machine's names and addresses) and "
        "the hosts of --allow-origin; any other name is refused (DNS rebinding)",
    )
    # A hub's administrator sets it for every student's lab (jupyter-server-proxy starts
    # uotcs-lab with a fixed command line; see docs/jupyterhub.md).
    env_lighting = os.environ.get(LIGHTING_ENV)
    if env_lighting is not None and env_lighting not in LIGHTINGS:
        p.error(f"{LIGHTING_ENV}={env_lighting!r} is not allowed; allowed: {' or '.join(LIGHTINGS)}")
    p.add_argument(
        "--lighting",
        choices=LIGHTINGS,
        default=env_lighting or "full",
        help="full (default, or $UOTCS_LAB_LIGHTING): viser's image-based lighting (an HDRI "
        "environment map) and shadows; plain: shadows and lights without the environment "
        "map, for machines with no graphics card, where it costs each page seconds of CPU "
        "on opening and a fifth of its drawing",
    )
    args = p.parse_args(argv)
    if args.max_sessions is None:
        args.max_sessions = DEFAULT_MAX_SESSIONS * args.workers
    if args.max_sessions_per_address is None:
        args.max_sessions_per_address = args.max_sessions
    if args.max_connections_per_address is None:
        from .server.connections import default_connections_per_address

        args.max_connections_per_address = default_connections_per_address(args.max_sessions)
    from .server.origins import normal_origin

    for origin in args.allow_origin:
        if normal_origin(origin) is None:
            p.error(
                f"--allow-origin {origin!r} is not an origin; allowed: http(s)://host[:port], e.g. "
                "http://lab.example.org:8080"
            )
    from .server.origins import normal_allowed_host

    for host in args.allow_host:
        if normal_allowed_host(host) is None:
            p.error(
                f"--allow-host {host!r} is not a host name or address; allowed: NAME or NAME:PORT, e.g. "
                "lab.example.org or 192.168.1.20:8080 ([v6] in brackets)"
            )
    if args.controller is not None:
        from .live.own_controller import controller_flag_problem

        if (problem := controller_flag_problem(args.controller)) is not None:
            p.error(problem)
    if args.instructor_token is not None:
        from .classroom.instructor import check_token_format

        try:
            check_token_format(args.instructor_token)
        except ValueError as exc:
            p.error(str(exc))
    if args.lessons is not None and not args.lessons.is_dir():
        what = "is not a folder" if args.lessons.exists() else "does not exist"
        given = f"--lessons {args.lessons}"
        if os.environ.get(LESSONS_ENV) and Path(os.environ[LESSONS_ENV]) == args.lessons:
            given = f"{LESSONS_ENV}={args.lessons}"
        p.error(f"{given} {what}; allowed: a folder of lesson files (NAME.toml)")
    args.lesson_dir = args.lessons  # None: the shipped lessons (resolved later: the core is slow to import)
    if args.lesson is not None:
        try:
            args.lesson = _load_lesson(args.lesson, args.lesson_dir)
        except ValueError as exc:  # exit status 2 with the message (it lists the known lessons)
            p.error(" ".join(str(exc).split()))
    from .server.startup import host_problem

    problem = host_problem(args.host)  # viser would hang on it, or wander off to other ports
    if problem is not None:
        p.error(problem)
    return args


def _load_lesson(name: str, directory=None):
    from uotcs_core.experiments.lessons import load_lesson

    # A LessonError (ValueError) names the known lessons.
    return load_lesson(name) if directory is None else load_lesson(name, directory)
