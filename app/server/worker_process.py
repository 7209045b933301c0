"""One worker process of ``uotcs-lab --workers N`` (``app.workers`` starts it): a whole
``Lab`` that serves the connections its parent hands it over a Unix socket pair.

It reads its configuration (the command line, its number, the hub's address and
authkey, the instructor token) as one JSON line on stdin, says ``R`` on the socket pair
once ready, ``c<id>`` for every connection that closes, ``b<n>`` to each beat ``B<n>``
(from its server's event loop: a worker whose loop is stuck does not answer), and
``X<reason>`` if this viser cannot be handed connections.

It stops when the socket pair reaches end of file. After ``Q`` that is the parent's
stop. Without it the parent is gone (killed): nobody serves the hub any more nor will
remove its folder, so the worker removes the folder, turns its hub link to a hub of
its own (``class_hub.HubLink``: its closing tabs' calls would each raise), says so in
one line and stops with exit code 0.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sys
import threading

__all__ = []


def _remove_hub_folder(address: str) -> None:
    """The parent's private folder of the hub's socket (``tempfile``), as its stop would."""
    for remove, path in ((os.unlink, address), (os.rmdir, os.path.dirname(address))):
        try:
            remove(path)
        except OSError:  # another worker was first, or something else is in it
            pass


def _worker_main(fd: int) -> int:
    """One worker: a whole ``Lab`` that serves the connections its parent hands it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C is the parent's to handle
    config = json.loads(sys.stdin.read())
    channel = socket.socket(fileno=fd)
    number = int(config["worker"])
    import logging

    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"uotcs-lab worker {number}: %(message)s"))
    log = logging.getLogger("uotcs_lab")
    log.addHandler(handler)
    from .. import viser_compat
    from .class_hub import HubLink, connect_hub
    from ..command_line import parse_args
    from .connections import BUSY_RESPONSE, descriptors_low, log_out_of_descriptors, raise_descriptor_limit
    from ..main import Lab

    raise_descriptor_limit()
    args = parse_args(config["argv"])
    hub = HubLink(connect_hub(config["hub"], bytes.fromhex(config["authkey"])), args.max_sessions)
    send_lock = threading.Lock()

    def say(data: bytes) -> None:
        with send_lock:
            try:
                channel.send(data)
            except OSError:  # the parent is gone: its end of file says so to the main loop
                pass

    from ..classroom.course_link import CourseLink

    with viser_compat.recording_servers() as recorded:
        lab = Lab(
            "127.0.0.1",
            0,
            max_sessions=args.max_sessions,
            lesson=args.lesson,
            instructor_token=config["token"],
            lesson_dir=args.lesson_dir,
            controller=args.controller,
            allow_origins=args.allow_origin,
            allow_hosts=args.allow_host,
            public_host=args.host,
            lighting=args.lighting,
            hub=hub,
            worker=number,
            freeze=True,
            connections_per_address=args.max_connections_per_address,
            course=CourseLink.from_environment(),  # on JupyterHub each worker joins the class itself
        )
    adopt = viser_compat.connection_adopter(lab.server, recorded)
    if adopt is None:
        say(
            f"Xthis viser gives no way to hand it connections (tested: viser {', '.join(viser_compat.TESTED_VERSIONS)})".encode()
        )
        lab.stop()
        return 1
    lab.ready.wait()
    say(b"R")
    stopping = False  # the parent said Q: its own stop
    try:
        while True:
            try:
                data, fds, _flags, _addr = socket.recv_fds(channel, 64, 1)
            except OSError:
                break
            if not data and not fds:
                break  # end of file: the parent stopped or is gone
            kind, rest = data[:1], data[1:]
            if kind == b"C":
                on_close = lambda cid=rest: say(b"c" + cid)
                if fds and descriptors_low(fds[0]):  # this process's own reserve (app.connections)
                    conn = socket.socket(fileno=fds[0])
                    try:
                        conn.send(BUSY_RESPONSE, socket.MSG_DONTWAIT)
                    except OSError:
                        pass
                    conn.close()
                    log_out_of_descriptors("new connections are answered 503 until others close", log=log)
                    on_close()
                elif fds:
                    adopt(socket.socket(fileno=fds[0]), on_close)
                else:  # MSG_CTRUNC: no descriptor left here to receive it in (the kernel closed it)
                    log_out_of_descriptors("a connection handed over by the parent was closed", log=log)
                    on_close()
            elif kind == b"B":
                if not viser_compat.call_on_server_loop(lab.server, lambda n=rest: say(b"b" + n)):
                    say(b"b" + rest)  # no loop to ask (another viser): this thread answers
            elif kind == b"Q":
                stopping = True
            for extra in fds[1:]:  # never sent (one a message); closed, not leaked
                os.close(extra)
    finally:
        if not stopping and hub.parent_gone():
            log.warning("the parent process is gone: this worker stops")
            hub.detach()
            _remove_hub_folder(config["hub"])
        lab.stop()
    return 0


if __name__ == "__main__":
    sys.exit(_worker_main(int(sys.argv[1])))
