"""The rig as a Gymnasium environment (issue 14): registration, API, physics, vector env.

The physics tests compare with ``simulation.simulate`` bit for bit: the environment is
the lab's plant, not a copy of it. The vector tests compare with Gymnasium's own
``SyncVectorEnv`` over single environments, in every autoreset mode.
"""

from __future__ import annotations

import ast
import math
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402

import uotcs_core.envs as envs  # noqa: E402
from uotcs_core.control import ControllerConfig, build_controller  # noqa: E402
from uotcs_core.envs import HelicopterEnv, HelicopterVectorEnv  # noqa: E402
from uotcs_core.experiments.scenarios import get_scenario, rig  # noqa: E402
from uotcs_core.model.bench import PLANTS  # noqa: E402
from uotcs_core.model.limits import LAB_STOPS, Saturation  # noqa: E402
from uotcs_core.simulation import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
E30 = math.radians(-30.0)


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)


# --- registration and the optional dependency --------------------------------------------


def test_pyproject_declares_the_entry_point_and_the_extras():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["entry-points"]["gymnasium.envs"] == {"UOTCS": "uotcs_core.envs:register_envs"}
    extras = project["optional-dependencies"]
    assert extras["gym"] == ["gymnasium>=1.0"]
    assert "gymnasium>=1.0" in extras["test"]
    assert not any(d.startswith("gymnasium") for d in project["dependencies"])


def test_the_installed_entry_point_registers_the_id_in_a_fresh_interpreter():
    proc = _python(
        "import gymnasium as gym\n"
        "from importlib.metadata import entry_points\n"
        "assert 'UOTCS/Helicopter-v0' not in gym.registry\n"
        "(ep,) = [e for e in entry_points(group='gymnasium.envs') if e.name == 'UOTCS']\n"
        "ep.load()()\n"
        "env = gym.make('UOTCS/Helicopter-v0', plant='bench')\n"
        "print(type(env.unwrapped).__name__, env.unwrapped.config.plant.name)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["HelicopterEnv", "bench"]


def test_make_with_the_module_prefix_needs_no_import():
    proc = _python(
        "import gymnasium as gym\n"
        "env = gym.make('uotcs_core.envs:UOTCS/Helicopter-v0')\n"
        "vec = gym.make_vec('UOTCS/Helicopter-v0', num_envs=3, task='random', autoreset_mode='SameStep')\n"
        "print(type(vec).__name__, vec.num_envs, vec.metadata['autoreset_mode'].value, vec.config.task.name)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["HelicopterVectorEnv", "3", "SameStep", "random"]


def test_without_gymnasium_the_import_says_what_to_install():
    proc = _python(
        "import sys; sys.modules['gymnasium'] = None\n"
        "import uotcs_core, uotcs_core.simulation  # the lab's core imports fine\n"
        "import uotcs_core.envs\n"
    )
    assert proc.returncode != 0
    assert "ImportError: uotcs_core.envs needs Gymnasium" in proc.stderr
    assert "pip install 'uotcs-lab[gym]'" in proc.stderr


def test_nothing_in_the_lab_imports_the_envs_or_gymnasium():
    offenders = []
    for folder in ("uotcs_core", "app"):
        for path in (ROOT / folder).rglob("*.py"):
            if "envs" in path.relative_to(ROOT).parts:
                continue
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom):  # from X import Y: both X and X.Y
                    names = [node.module or ""] + [f"{node.module or ''}.{a.name}" for a in node.names]
                else:
                    continue
                if any(n.split(".")[0] == "gymnasium" or "envs" in n.split(".") for n in names):
                    offenders.append(str(path.relative_to(ROOT)))
    assert not offenders, offenders
    proc = _python(
        "import sys, uotcs_core, uotcs_core.cli, uotcs_core.experiments.fairfight\n"
        "print(sorted(m for m in sys.modules if m.startswith('gymnasium') or m == 'uotcs_core.envs'))"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


# --- the single environment ----------------------------------------------------------------


@pytest.mark.parametrize(
    "options", [{}, {"plant": "bench"}, {"task": "random"}, {"task": "random", "plant": "bench", "period": 0.002}]
)
def test_passes_gymnasiums_env_checker(options):
    env = gym.make("UOTCS/Helicopter-v0", **options)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # the only remarks allowed: the rates' bounds are infinite (they are, physically)
    others = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not others, others


def test_spaces_and_the_first_observation_of_fig11():
    env = HelicopterEnv()
    assert env.action_space.low.tolist() == [0.0, 0.0] and env.action_space.high.tolist() == [0.5, 0.5]
    assert env.observation_space.shape == (8,) and env.observation_space.dtype == np.float64
    obs, info = env.reset(seed=0)
    assert obs.tolist() == [0.0, E30, 0.0, 0.0, 0.0, 0.0, -E30, 0.0]
    assert env.observation_space.contains(obs)
    assert info["t_s"] == 0.0 and info["setpoint"].tolist() == [0.0, 0.0]
    # the rig is the paper's fig. 11 rig: balanced at −30°, it stays there with the motors off
    assert env.config.params == rig(get_scenario("fig11"))
    obs, reward, terminated, truncated, info = env.step([0.0, 0.0])
    assert abs(obs[1] - E30) < 1e-9 and not terminated and not truncated
    assert info["t_s"] == pytest.approx(0.01)


def test_reward_is_the_documented_cost_with_its_weights():
    for weights in (None, {"elevation": 2.0, "pitch": 3.0, "effort": 5.0}):
        env = HelicopterEnv(task="random", weights=weights)
        w = {**envs.DEFAULT_WEIGHTS, **(weights or {})}
        _, info = env.reset(seed=4)
        sp = info["setpoint"]
        u = np.array([0.3, 0.1])
        _, reward, *_, info = env.step(u)
        e = sp - info["state"][1:3]
        expected = -0.01 * (w["elevation"] * e[0] ** 2 + w["pitch"] * e[1] ** 2 + w["effort"] * (u @ u))
        assert reward == pytest.approx(expected, rel=1e-12)
    # a command beyond the saturation is clipped before it costs or acts
    a, b = HelicopterEnv(), HelicopterEnv()
    a.reset(seed=0), b.reset(seed=0)
    assert a.step([0.9, -1.0])[1:][0] == b.step([0.5, 0.0])[1]


def test_a_mechanical_stop_terminates_with_the_cost_of_the_time_lost():
    env = HelicopterEnv()
    env.reset(seed=0)
    for k in range(1, 2500):
        obs, reward, terminated, truncated, info = env.step([0.5, 0.5])
        if terminated:
            break
    assert terminated and not truncated
    assert obs[1] == pytest.approx(LAB_STOPS.elevation[1], abs=1e-12)  # held at +45°
    e = -info["state"][1]
    lost = (2500 - k) * 0.01
    assert reward == pytest.approx(-0.01 * (e**2 + 0.1 * 0.5) - 1.0 * lost, rel=1e-9)


def test_truncation_at_the_time_limit():
    env = HelicopterEnv(time_limit=0.5)
    env.reset(seed=0)
    flags = [env.step([0.0, 0.0])[2:4] for _ in range(50)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])
    assert HelicopterEnv().config.max_steps == 2500  # fig11: 25 s at 10 ms
    assert HelicopterEnv(task="random", period=0.002).config.max_steps == 10000  # 20 s at 2 ms


def test_a_non_finite_state_terminates_and_keeps_the_last_finite_observation(monkeypatch):
    env = HelicopterEnv()
    obs0, _ = env.reset(seed=0)

    def blow_up(states, n):  # the stepper's physics gives a non-finite state
        for s in states:
            s.x = np.full((1, 6), np.nan)

    monkeypatch.setattr("uotcs_core.envs.rigs.advance", blow_up)
    obs, reward, terminated, truncated, info = env.step([0.1, 0.1])
    assert terminated and np.array_equal(obs, obs0) and np.all(np.isfinite(info["state"]))
    assert reward == pytest.approx(-1.0 * 24.99)


def test_the_random_task_is_deterministic_under_its_seed():
    def episode(seed):
        env = HelicopterEnv(task="random", plant="bench", time_limit=6.0)
        obs, info = env.reset(seed=seed)
        rows, sps = [obs], {tuple(info["setpoint"])}
        for k in range(600):
            obs, r, te, tr, info = env.step([0.12 + 0.02 * math.sin(k / 30), 0.1])
            rows.append(obs)
            sps.add(tuple(info["setpoint"]))
        return np.array(rows), sps

    a, sa = episode(7)
    b, sb = episode(7)
    c, sc = episode(8)
    assert np.array_equal(a, b) and sa == sb
    assert len(sa) == 2  # a new setpoint after 5 s
    assert not np.array_equal(a, c) and sa != sc
    for elevation, pitch in sa:
        assert -30 <= math.degrees(elevation) <= 30 and -10 <= math.degrees(pitch) <= 10


def test_a_reset_starts_afresh_rotors_encoders_clock_and_setpoints():
    def episode(env, seed):
        obs, info = env.reset(seed=seed)
        rows = [obs]
        for k in range(150):
            obs, reward, terminated, truncated, info = env.step([0.5 * (k % 7 < 4), 0.3])
            rows.append(np.append(obs, [reward, info["t_s"]]))
        return rows

    used = HelicopterEnv(plant="bench", task="random", time_limit=10.0)
    episode(used, 1)  # spins the rotors up, moves the encoders' history and the clock
    again, fresh = episode(used, 2), episode(HelicopterEnv(plant="bench", task="random", time_limit=10.0), 2)
    assert all(np.array_equal(a, b) for a, b in zip(again, fresh))


@pytest.mark.parametrize("plant", ["paper", "bench"])
@pytest.mark.parametrize("period", [0.01, 0.002])
def test_flying_the_flc_through_the_env_is_simulate_bit_for_bit(plant, period):
    """The env is ``simulate``'s plant: same saturation, ZOH, RK4, stops, rotor lag, encoders."""
    params, T = rig(get_scenario("fig11")), 4.0
    cfg = ControllerConfig("flc", "flc", period=period)
    bench = PLANTS[plant]
    run = simulate(
        params,
        [0.0, E30, 0.0],
        T,
        controller=build_controller(params, cfg),
        reference=(math.nan, 0.0, 0.0),
        saturation=Saturation(),
        stops=LAB_STOPS,
        actuators=bench.actuators,
        sensors=bench.sensors,
        friction=bench.friction,
    )
    env = HelicopterEnv(plant=plant, period=period, time_limit=T)
    flc = build_controller(params, cfg)
    flc.reset()
    obs, info = env.reset(seed=0)
    states, done = [info["state"]], False
    while not done:
        u = flc.update(info["t_s"], obs[:6], np.array([math.nan, *info["setpoint"]]))
        obs, _, terminated, truncated, info = env.step(u)
        states.append(info["state"])
        done = terminated or truncated
    n_hold = round(period / 0.002)
    assert np.array_equal(np.array(states), run.x[::n_hold])


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"period": 0.003}, "whole multiple"),
        ({"plant": "lab"}, "unknown plant"),
        ({"task": "fig12"}, "unknown task"),
        ({"weights": {"rate": 1}}, "rate"),
        ({"weights": {"effort": -1}}, "effort"),
        ({"f_max": 5.0}, "f_max"),
        ({"time_limit": 0}, "time_limit"),
    ],
)
def test_bad_options_are_refused_by_name(bad, match):
    with pytest.raises(ValueError, match=match):
        HelicopterEnv(**bad)
    with pytest.raises(ValueError, match=match):
        HelicopterVectorEnv(2, **bad)


# --- the native vector environment ------------------------------------------------------------


def _same(a, b, path="") -> None:
    """Equal values, dtypes and keys, through Gymnasium's info dicts and object arrays."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (path, sorted(a), sorted(b))
        for key in a:
            _same(a[key], b[key], f"{path}/{key}")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert b.dtype == object and len(a) == len(b), path
        for x, y in zip(a, b):
            assert (x is None and y is None) or np.array_equal(x, y), path
    else:
        assert np.asarray(a).dtype == np.asarray(b).dtype, (path, np.asarray(a).dtype, np.asarray(b).dtype)
        assert np.array_equal(a, b), (path, a, b)


def _compare_with_sync(n, steps, mode, options, seed=3):
    sync = SyncVectorEnv([lambda: HelicopterEnv(**options) for _ in range(n)], autoreset_mode=mode)
    vec = HelicopterVectorEnv(n, autoreset_mode=mode, **options)
    for x, y in zip(sync.reset(seed=seed), vec.reset(seed=seed)):
        _same(x, y)
    rng = np.random.default_rng(1)
    # every other row climbs hard (it reaches the +45° stop), the rest hover (truncated)
    base = np.where(np.arange(n)[:, None] % 2 == 0, 0.45, 0.08)
    ended = np.zeros(n, dtype=bool)
    n_term = n_trunc = 0
    for _ in range(steps):
        if mode == AutoresetMode.DISABLED and ended.any():
            for x, y in zip(
                sync.reset(options={"reset_mask": ended.copy()}), vec.reset(options={"reset_mask": ended.copy()})
            ):
                _same(x, y)
        actions = base + rng.uniform(-0.05, 0.05, (n, 2))
        a, b = sync.step(actions), vec.step(actions)
        for x, y in zip(a, b):
            _same(x, y)
        ended = a[2] | a[3]
        n_term, n_trunc = n_term + a[2].sum(), n_trunc + a[3].sum()
    return n_term, n_trunc


@pytest.mark.parametrize("mode", list(AutoresetMode))
@pytest.mark.parametrize(
    "options", [{"time_limit": 3.0}, {"task": "random", "plant": "bench", "time_limit": 3.0, "period": 0.004}]
)
def test_the_vector_env_is_n_single_envs_step_for_step(mode, options):
    n_term, n_trunc = _compare_with_sync(6, round(4.0 / options.get("period", 0.01)), mode, options)  # 4 s
    assert n_term > 0 and n_trunc > 0  # both ends of an episode, and the resets after them, were compared


def test_the_vector_env_equals_single_envs_on_the_parallel_kernel_too():
    # 256 rows x 5 RK4 steps is past step_batch's threshold for the multi-core kernel
    _, n_trunc = _compare_with_sync(256, 80, AutoresetMode.NEXT_STEP, {"task": "random", "time_limit": 0.5})
    assert n_trunc == 256  # every row ended once and was reset


def test_the_vector_env_seeds_rows_like_sync_and_keeps_their_generators():
    vec = HelicopterVectorEnv(3, task="random")
    vec.reset(seed=[5, None, 7])
    assert vec.np_random_seed[0] == 5 and vec.np_random_seed[2] == 7
    single = HelicopterEnv(task="random")
    _, info = single.reset(seed=7)
    assert np.array_equal(vec._rigs.setpoints[2], single._rigs.setpoints[0])
    first = vec._rigs.setpoints.copy()
    vec.reset()  # no seed: each row draws on from its own generator
    _, info = single.reset()
    assert np.array_equal(vec._rigs.setpoints[2], single._rigs.setpoints[0])
    assert not np.array_equal(first[2], vec._rigs.setpoints[2])


def test_disabled_autoreset_refuses_to_step_an_ended_row():
    vec = HelicopterVectorEnv(2, time_limit=0.02, autoreset_mode="Disabled")
    vec.reset(seed=0)
    vec.step(np.zeros((2, 2)))
    *_, truncated, _ = vec.step(np.zeros((2, 2)))
    assert truncated.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        vec.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": [True, False]})
    vec.reset(options={"reset_mask": np.array([True, True])})
    vec.step(np.zeros((2, 2)))


def test_sensor_restart_of_some_rows_equals_a_new_bench_for_them():
    sensors = PLANTS["bench"].sensors
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.5, 0.5, (4, 6))
    both = sensors.start()
    both.measure(x, 0.01)
    x2 = x + 0.01
    rows = np.array([False, True, False, True])
    read = both.restart(x2, rows)
    fresh = sensors.start()
    assert np.array_equal(read, fresh.measure(x2[rows], 0.01))
    alone = sensors.start()
    alone.measure(x[~rows], 0.01)
    x3 = x2 + 0.02
    after = both.measure(x3, 0.01)
    assert np.array_equal(after[rows], fresh.measure(x3[rows], 0.01))  # restarted rows: as a new bench
    assert np.array_equal(after[~rows], alone.measure(x3[~rows], 0.01))  # the others: their own history


def test_the_compiled_bookkeeping_is_the_numpy_arithmetic_it_replaced():
    """``Rigs.step``'s reward, flags, lost-row rule and observation run in one compiled loop;
    row by row they must be the numpy formulas (kept here as the oracle) to the last bit:
    rows at each stop, a non-finite row, travel wrapped across ±π, the last step."""
    from uotcs_core.envs import rigs

    rng = np.random.default_rng(3)
    n, period, max_steps = 257, 0.01, 40
    w = {"elevation": 1.3, "pitch": 0.7, "effort": 0.1, "stop": 2.0}
    lo, hi = rigs._LO, rigs._HI
    x_before = rng.normal(0.0, 0.3, (n, 6))
    x = rng.normal(0.0, 0.3, (n, 6))
    x[:, 0] = rng.uniform(-20.0, 20.0, n)
    x[0, 1], x[1, 2], x[2, 1] = lo[1], hi[2], hi[1] + 0.01
    x[3, 4], x[4, 0] = np.nan, np.inf
    u = rng.uniform(0.0, 0.5, (n, 2))
    sp = rng.uniform(-0.5, 0.5, (n, 2))
    steps = rng.integers(0, max_steps, n)
    steps[5] = max_steps - 1

    # the numpy it replaced
    finite = np.isfinite(x).all(axis=1)
    xw = x.copy()
    xw[~finite] = x_before[~finite]
    steps_w = steps + 1
    e = sp - xw[:, 1:3]
    cost = w["elevation"] * e[:, 0] ** 2 + w["pitch"] * e[:, 1] ** 2 + w["effort"] * (u[:, 0] ** 2 + u[:, 1] ** 2)
    terminated_w = ((xw[:, :3] <= lo) | (xw[:, :3] >= hi)).any(axis=1) | ~finite
    truncated_w = steps_w >= max_steps
    remaining = np.maximum(max_steps - steps_w, 0) * period
    reward_w = np.where(finite, -period * cost, 0.0) - np.where(terminated_w, w["stop"] * remaining, 0.0)
    obs_w = np.empty((n, 8))
    obs_w[:, 0] = np.remainder(xw[:, 0] + math.pi, 2 * math.pi) - math.pi
    obs_w[:, 1:6] = xw[:, 1:6]
    obs_w[:, 6:8] = sp - xw[:, 1:3]

    reward, terminated, truncated = np.empty(n), np.empty(n, dtype=bool), np.empty(n, dtype=bool)
    rigs._score(
        x,
        x_before,
        u,
        sp,
        steps,
        max_steps,
        period,
        w["elevation"],
        w["pitch"],
        w["effort"],
        w["stop"],
        lo,
        hi,
        reward,
        terminated,
        truncated,
    )
    np.testing.assert_array_equal(x, xw)
    np.testing.assert_array_equal(steps, steps_w)
    np.testing.assert_array_equal(reward, reward_w)
    np.testing.assert_array_equal(terminated, terminated_w)
    np.testing.assert_array_equal(truncated, truncated_w)
    assert terminated[:5].all() and truncated[5] and not terminated[6:].all()
    np.testing.assert_array_equal(rigs.observation(xw, sp), obs_w)
    np.testing.assert_array_equal(rigs.observation(xw[7], sp[7]), obs_w[7])  # one row: shape (8,)
