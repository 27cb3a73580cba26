"""MuJoCo C as the engine's simulator (impl "c"): the same trials as `speeds_c`, faults, memory."""

import dataclasses

import jax
import mujoco
import numpy as np
import pytest

from lsevo.engine import Engine
from lsevo.experiment import config, plan
from lsevo.robots import suite
from lsevo.sim import backend, cpg, simulators
from lsevo.sim.config import Lanes, SimConfig
from lsevo.sim.mjcf import mj_model
from lsevo.sim.trial import (
    SETPOINT_ROWS,
    batch_setpoints,
    make_trial,
    num_periods,
    reset_state,
    speed_c,
    speeds_c,
    speeds_c_many,
)

C = SimConfig(impl="c")
TICKS = """
[experiment]
learners = ["revde", "random"]
robots = ["spider", "gecko"]
repetitions = 2
budget = 40
trial_seconds = 0.5
seed = 5
[simulation]
impl = "c"
"""


def test_auto_is_mujoco_c_on_a_cpu():
    assert jax.default_backend() == "cpu"
    assert backend.resolve("auto") == "c" and backend.resolved(SimConfig()).impl == "c"
    assert backend.resolve("warp") == "warp"
    assert backend.resolved(SimConfig(), "jax").impl == "jax"  # an override, resolved
    assert backend.resolved(SimConfig(impl="jax"), "auto").impl == "c"
    with pytest.raises(ValueError, match="impl must be one of"):
        SimConfig(impl="mjx")


def test_engine_ticks_give_the_speeds_of_speeds_c(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(TICKS)
    engine = Engine(plan.experiment(config.load(path)))
    assert isinstance(engine.simulator, simulators.SIMULATORS["c"])
    assert len(engine.simulator.batches) == 1  # one batch of every robot: nothing is padded
    states, rows = engine.init(), []
    for tick in range(2):
        states, evaluations, lanes = engine.tick(states, tick)
        frame = engine.rows(evaluations)
        assert sum(lanes) == len(frame)  # MuJoCo C runs the real requests alone
        rows.append(frame)
    for robot in ("spider", "gecko"):
        frame = [f[f.robot == robot] for f in rows]
        params = np.concatenate([np.stack(f.params.to_numpy()) for f in frame])
        fitness = np.concatenate([f.fitness.to_numpy() for f in frame])
        # rows of a tick padded to the widest robot; the robot's own parameters come first
        d = cpg.network(suite.load(robot)).num_params
        expected = speeds_c(suite.load(robot), params[:, :d].astype(np.float32), C, 0.5)
        # stored as MuJoCo C computed them (float64), not as the float32 learners are told
        np.testing.assert_array_equal(fitness, expected)


def test_simulating_a_batch_equals_each_robots_own_trial():
    names = ["spider", "gecko", "snake"]
    bodies = [suite.load(n) for n in names]
    simulator = simulators.build(C, num_periods(0.5, C), names, bodies, lanes=Lanes(threads=2))
    slots = np.array([2, 0, 1, 0, 2, 1])
    width = simulator.batches[0].max_params
    params = np.asarray(jax.random.uniform(jax.random.key(3), (6, width)), np.float32)
    speeds = simulator.simulate(0, slots, params, 5)  # the last lane is no request
    assert np.isnan(speeds[5])
    slots, params, speeds = slots[:5], params[:5], speeds[:5]
    for r, body in enumerate(bodies):
        d = cpg.network(body).num_params
        own = make_trial(body, C, 0.5)(params[slots == r, :d])
        np.testing.assert_array_equal(speeds[slots == r], own)


def test_set_points_do_not_depend_on_the_batch_they_came_in():
    body = suite.load("gecko")
    net, periods = cpg.network(body), num_periods(0.5, C)
    params = np.asarray(jax.random.uniform(jax.random.key(0), (SETPOINT_ROWS + 5, net.num_params)))
    together = batch_setpoints(net, C, periods, params)
    alone = np.concatenate([batch_setpoints(net, C, periods, params[i : i + 1]) for i in (0, 36)])
    np.testing.assert_array_equal(together[[0, 36]], alone)
    assert together.shape == (SETPOINT_ROWS + 5, periods * C.substeps, net.num_hinges)


def test_many_chunks_and_jobs_share_one_pool():
    gecko, spider = suite.load("gecko"), suite.load("spider")
    jobs = []
    for body, n in ((gecko, 2 * SETPOINT_ROWS + 3), (spider, 4)):
        net = cpg.network(body)
        params = np.asarray(jax.random.uniform(jax.random.key(n), (n, net.num_params)))
        jobs.append((mj_model(body, C), net, params.astype(np.float32)))
    periods = num_periods(0.25, C)
    together = speeds_c_many(jobs, C, periods, threads=2)
    for (model, net, params), speeds in zip(jobs, together, strict=True):
        one = speeds_c_many([(model, net, params[-3:])], C, periods, threads=1)[0]
        np.testing.assert_array_equal(speeds[-3:], one)
        assert np.isfinite(speeds).all() and (speeds > 0).all()


def test_speed_is_the_planar_displacement_over_the_trial():
    state0 = np.zeros(10)
    final = state0.copy()
    final[0], final[1:3] = 1.0, (0.03, 0.04)  # 5 cm in 1 s: 200 steps of 5 ms
    assert speed_c(state0, final, 200, C) == pytest.approx(5.0)


def test_a_trial_mujoco_reset_after_a_blow_up_is_unstable():
    # MuJoCo C resets the data when the acceleration blows up: the state stays finite, but the
    # clock restarts; the trial must count as unstable, not as a trial from the reset pose.
    state0 = np.zeros(10)
    final = state0.copy()
    final[0] = 0.4  # 0.6 s lost in a 1 s trial
    assert np.isnan(speed_c(state0, final, 200, C))
    final[0], final[3] = 1.0, np.inf
    assert np.isnan(speed_c(state0, final, 200, C))


def test_a_real_blow_up_gives_nan():
    body = suite.load("spider")
    # 125 ms Euler steps of stiff servos: MuJoCo warns of a huge acceleration and resets
    wild = SimConfig(impl="c", kp=1e4, timestep=0.125, integrator="Euler")
    params = np.asarray(jax.random.uniform(jax.random.key(2), (2, 18)), np.float32)
    model = mj_model(body, wild)
    net = cpg.network(body)
    speeds = speeds_c_many([(model, net, params)], wild, num_periods(2.0, wild))[0]
    assert np.isnan(speeds).all()
    assert reset_state(model)[0] == 0.0


def test_rollout_states_and_speeds_c_agree():
    from lsevo.sim.trial import rollout_c

    body = suite.load("gecko")
    params = np.asarray(jax.random.uniform(jax.random.key(4), (3, 13)), np.float32)
    states, speeds = rollout_c(body, params, C, 0.5)
    np.testing.assert_array_equal(speeds, speeds_c(body, params, C, 0.5))
    assert states.shape[:2] == (3, num_periods(0.5, C) * C.substeps + 1)
    assert (
        mujoco.mj_stateSize(mj_model(body, C), mujoco.mjtState.mjSTATE_FULLPHYSICS)
        == (states.shape[2])
    )


def test_threads_is_an_engine_setting_outside_the_experiment(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(TICKS + "[engine]\nthreads = 3\n")
    cfg = config.load(path)
    assert cfg.shared.lanes.threads == 3 and "threads" not in cfg.to_dict()["engine"]
    path.write_text(TICKS + "[engine]\nthreads = 0\n")
    with pytest.raises(config.ConfigError, match="engine.threads must be a positive integer"):
        config.load(path)


def test_the_codes_motor_mapping_saturates_negative_outputs():
    from lsevo.sim.trial import motor_target

    out = np.array([-0.8, -0.1, 0.0, 0.25, 1.0], np.float32)
    np.testing.assert_allclose(motor_target(out, C), out * C.joint_range, rtol=1e-6)
    code = C.replace(motor_mapping="code")
    # the code clips its output to [1e-5, 0.99999], then maps it to 2 out - 1 rad
    low, high = 2 * 1e-5 - 1, 2 * 0.99999 - 1
    np.testing.assert_allclose(motor_target(out, code), [low, low, low, -0.5, high], rtol=1e-6)
    net = cpg.network(suite.load("gecko"))
    params = np.asarray(jax.random.uniform(jax.random.key(7), (2, net.num_params)))
    u = batch_setpoints(net, code, num_periods(1.0, code), params)
    assert u.min() >= -1.0 - 1e-6 and u.max() <= 1.0 + 1e-6
    assert not np.allclose(u, batch_setpoints(net, C, num_periods(1.0, C), params))
    with pytest.raises(ValueError, match="motor_mapping"):
        SimConfig(motor_mapping="tanh")


def test_a_c_run_resumed_after_sigkill_equals_an_uninterrupted_one(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    import pandas as pd

    from lsevo.store import checkpoint

    path = tmp_path / "c.toml"
    path.write_text(TICKS.replace("budget = 40", "budget = 300").replace("0.5", "1.0"))

    def run(out):
        cmd = [sys.executable, "-m", "lsevo.cli", "run", str(path), "--out", str(out)]
        return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def rows(out):
        frame = pd.read_parquet(out / "evaluations")
        frame["params"] = frame["params"].map(tuple)
        keys = ["learner", "robot", "repetition", "evaluation"]
        return frame.sort_values(keys).reset_index(drop=True)

    whole = run(tmp_path / "whole")
    assert whole.wait(timeout=600) == 0, whole.stderr.read()
    killed = run(tmp_path / "killed")
    deadline = time.time() + 600
    while not (tmp_path / "killed" / checkpoint.CHECKPOINT).exists():
        assert killed.poll() is None and time.time() < deadline
        time.sleep(0.02)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    assert 0 < len(pd.read_parquet(tmp_path / "killed" / "evaluations")) < 2 * 2 * 2 * 300
    resumed = run(tmp_path / "killed")
    assert resumed.wait(timeout=600) == 0, resumed.stderr.read()
    pd.testing.assert_frame_equal(rows(tmp_path / "killed"), rows(tmp_path / "whole"))


def test_a_poisoned_controller_is_unstable_in_mujoco_c():
    body = suite.load("spider")
    params = np.array(jax.random.uniform(jax.random.key(8), (2, 18)), np.float32)
    params[1, 3] = np.nan
    speeds = speeds_c(body, params, C, 0.5)
    assert np.isfinite(speeds[0]) and np.isnan(speeds[1])


def test_the_engine_takes_legacy_keys_as_typed_ones(tmp_path):
    path = tmp_path / "keys.toml"
    path.write_text(TICKS)
    cfg = config.load(path)
    runs = plan.experiment(cfg).runs
    legacy = [jax.random.PRNGKey(i) for i in range(len(runs))]
    typed = [jax.random.wrap_key_data(k) for k in legacy]
    frames = []
    for keys in (legacy, typed):
        keyed = tuple(dataclasses.replace(r, key=k) for r, k in zip(runs, keys, strict=True))
        engine = Engine(dataclasses.replace(plan.experiment(cfg), runs=keyed))
        frames.append(engine.rows(engine.tick(engine.init(), 0)[1]))
    np.testing.assert_array_equal(frames[0].fitness, frames[1].fitness)
