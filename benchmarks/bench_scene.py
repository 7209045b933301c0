"""Scene update cost: server CPU per ``HelicopterScene.set_state`` call.

    python benchmarks/bench_scene.py

One helicopter on a real ``viser.ViserServer`` (127.0.0.1, no browser connected), each
call inside ``server.atomic()`` as the session loop does it, with a new pose and new
thrusts every call (so every node update is really sent). The joint nodes are posed in
closed form (``joint_poses``; ``frames()`` is shown for comparison). The DH frames hang from the
joint nodes, so showing them should cost nothing per call: the message count shows it.
Prints medians of repeats, in process CPU time (all threads of this process).
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import viser

from uotcs_lab.scene.rig import HelicopterScene, joint_poses, link_poses
from uotcs_lab.viser_compat import scene_message_buffer
from uotcs_core.model.kinematics import frames
from uotcs_core.model.params import Params

N_CALLS = 2000


def _median_us_per_call(fn, n=N_CALLS, repeats=5) -> float:
    # Process CPU time (all threads): it includes the work viser's event-loop thread does
    # to send what we queued, and it is far less sensitive than wall time to other
    # processes sharing the cores.
    fn(200)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn(n)
        times.append(time.process_time() - t0)
    return statistics.median(times) / n * 1e6


class _MessageCounter:
    """Counts the messages the scene pushes to viser's outgoing buffer (load-independent)."""

    def __init__(self, server: viser.ViserServer) -> None:
        buffer = scene_message_buffer(server)
        assert buffer is not None, f"viser {viser.__version__}: no scene message buffer to count"
        self.count, push = 0, buffer.push

        def counting_push(message):
            self.count += 1
            push(message)

        buffer.push = counting_push


def main() -> None:
    params = Params()
    rng = np.random.default_rng(0)
    qs = rng.uniform([-3, -0.8, -1], [3, 0.8, 1], size=(N_CALLS, 3))
    thrusts = rng.uniform(0.05, 0.9, size=(N_CALLS, 2))

    t = _median_us_per_call(lambda n: [frames(params, qs[i]) for i in range(n)])
    print(f"kinematics.frames() alone:                    {t:7.1f} us/call")
    t = _median_us_per_call(lambda n: [link_poses(params, qs[i]) for i in range(n)])
    print(f"scene.link_poses() (frames + 3 products):     {t:7.1f} us/call")
    t = _median_us_per_call(lambda n: [joint_poses(params, qs[i]) for i in range(n)])
    print(f"scene.joint_poses() (closed form, per tick):  {t:7.1f} us/call")

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        t0 = time.process_time()
        heli = HelicopterScene(server.scene, params)
        print(f"HelicopterScene(...) construction:            {(time.process_time() - t0) * 1e3:7.1f} ms")

        def empty(n):
            for _ in range(n):
                with server.atomic():
                    pass

        t = _median_us_per_call(empty)
        print(f"empty server.atomic() (fixed cost per tick):  {t:7.1f} us/call")

        def run(n, scenes=(heli,)):
            for i in range(n):
                with server.atomic():
                    for s in scenes:
                        s.set_state(qs[i], thrusts[i], f_max=1.0, now=i / 60.0)

        counter = _MessageCounter(server)
        for frames_shown in (False, True):
            heli.show_frames(frames_shown)
            counter.count = 0
            run(100)
            print(
                f"messages per set_state, DH frames {'shown ' if frames_shown else 'hidden'}:  "
                f"{counter.count / 100:7.1f}"
            )
        heli.show_frames(False)

        def run_same(n):
            for i in range(n):
                with server.atomic():
                    heli.set_state(qs[0], thrusts[0], f_max=1.0, now=0.0)

        t = _median_us_per_call(run)
        print(f"set_state in atomic(), frames hidden:         {t:7.1f} us/call")
        heli.show_frames(True)
        t = _median_us_per_call(run)
        print(f"set_state in atomic(), DH frames shown:       {t:7.1f} us/call")
        heli.show_frames(False)
        t = _median_us_per_call(run_same)
        print(f"set_state in atomic(), nothing changed:       {t:7.1f} us/call")
        thrusts[:] = 0.0
        t = _median_us_per_call(run)
        print(f"set_state in atomic(), motors off:            {t:7.1f} us/call")
        thrusts[:] = rng.uniform(0.05, 0.9, size=(N_CALLS, 2))
        ghost = HelicopterScene(
            server.scene, params, prefix="/ghost", opacity=0.35, color_scheme="ghost", show_fixed=False
        )
        t = _median_us_per_call(lambda n: run(n, (heli, ghost)))
        print(f"main + ghost, one atomic():                   {t:7.1f} us/tick")

        lw = iter(np.linspace(0.15, 0.27, 10_000))
        t = _median_us_per_call(lambda n: [heli.set_params(params.replace(Lw=next(lw))) for _ in range(n)], 100, 3)
        print(f"set_params(Lw only: moves one node):          {t:7.1f} us/call")
        laf = iter(np.linspace(0.4, 0.6, 10_000))
        t = _median_us_per_call(lambda n: [heli.set_params(params.replace(Laf=next(laf))) for _ in range(n)], 50, 3)
        print(f"set_params(Laf: rebuilds beam + bearing):     {t:7.1f} us/call")
    finally:
        server.stop()


if __name__ == "__main__":
    main()
