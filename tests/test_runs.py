"""Every shipped config runs and behaves as its paper figure describes; runs are deterministic."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from conftest import run_config
from twoarm_mj.model.loading import load_config
from twoarm_mj.analysis.metrics import settling_time, summarize
from twoarm_mj.loop import Simulation, simulate
from twoarm_mj.loop.divergence import BAD_WARNINGS, mujoco_reason, warning_counts
from twoarm_mj.sweep.engines import run_chunk

def _force(name):
    return run_config(name).trace["force"]


def test_critical_gains_regulate_fastest_and_without_overshoot():
    s = {n: summarize(run_config(n)) for n in ("fig2_overdamped", "fig3_critical", "fig4_underdamped")}
    assert s["fig3_critical"].settling_time_force < s["fig4_underdamped"].settling_time_force
    assert s["fig3_critical"].settling_time_force < s["fig2_overdamped"].settling_time_force / 2
    band = s["fig3_critical"].force_band
    f3 = _force("fig3_critical")
    assert (f3[:, :2] > -band).all(), "critically damped: F_x, F_y never swing past zero"


def test_underdamped_force_oscillates_then_settles():
    f = _force("fig4_underdamped")[:, 1]
    crossings = np.count_nonzero(np.diff(np.sign(f[np.abs(f) > 0.05])) != 0)
    assert crossings >= 3
    assert abs(f[-1]) < 0.01


def test_overdamped_leader_lags_its_command():
    slow, fast = summarize(run_config("fig2_overdamped")), summarize(run_config("fig3_critical"))
    assert slow.settling_time_position > 2 * fast.settling_time_position


def test_small_gains_diverge_and_the_run_stops_at_once():
    result = run_config("fig5_small_gains")
    summary = summarize(result)
    div = result.divergence
    assert div is not None and summary.diverged_at == pytest.approx(div.time)
    assert summary.steps == div.step + 1 < round(result.config.sim.duration / result.config.sim.timestep)
    # the force grew before the stop: the loop is unstable, not merely slow
    assert summary.max_force_norm > 1.3 * np.linalg.norm(result.config.task.initial_force)
    assert "follower Jacobian" in div.reason or "velocity" in div.reason or "force" in div.reason


def test_runs_are_bit_identical():
    cfg = load_config(None, ["sim.duration=0.4", "follower.kd=12", "leader.kd=12"])
    a, b = simulate(cfg).trace.data, simulate(cfg).trace.data
    assert a.tobytes() == b.tobytes()


def test_a_blow_up_stops_the_run_where_it_happens():
    cfg = load_config(None, ["sim.integrator=Euler", "sim.timestep=0.05", "sim.duration=5"])
    result = simulate(cfg)
    assert result.divergence is not None and len(result.trace) < 100
    assert (np.diff(result.trace["time"]) > 0).all(), "time never jumps back"


def test_mujoco_auto_reset_is_off_and_its_warning_stops_the_run():
    sim = Simulation(load_config())
    d = sim.params.initial_data()
    warn0 = warning_counts(d)
    q_before = d.qpos.copy()
    d.qvel[0] = np.nan
    said: list[str] = []
    mujoco.set_mju_user_warning(said.append)  # keep MuJoCo's text out of MUJOCO_LOG.TXT
    try:
        mujoco.mj_step(sim.model, d)
    finally:
        mujoco.set_mju_user_warning(None)
    assert said and "QVEL" in said[0]
    assert d.time > 0 and not np.array_equal(d.qpos, sim.model.qpos0), "no silent reset"
    assert not np.isfinite(d.qpos[0]) or d.qpos[0] != q_before[0]
    reason = mujoco_reason(warning_counts(d), warn0, [d.warning[w].lastinfo for w in BAD_WARNINGS])
    assert reason is not None and "MuJoCo warning: bad qvel" in reason


def test_settling_time_is_first_time_after_which_values_stay_in_band():
    t = np.arange(6) * 0.5
    assert settling_time(np.array([5, 3, 0.5, 2, 0.4, 0.1]), 1.0, t) == 2.0
    assert settling_time(np.array([5, 3, 0.5, 0.4, 0.3, 2]), 1.0, t) is None
    assert settling_time(np.zeros(6), 1.0, t) == 0.0
    assert settling_time(np.array([0, 0, np.nan, 0, 0, 0]), 1.0, t) == 1.5


@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_bad_ctrl_that_mujoco_zeroes_stops_the_run_at_that_step(backend, tmp_path, monkeypatch):
    # MuJoCo zeroes a ctrl above 1e10 and goes on: without a look at its warning counters
    # after every step the run would carry on with the leader's torques silently dropped
    monkeypatch.chdir(tmp_path)
    cfg = load_config(None, [f"sim.backend={backend}", "sim.duration=0.3", "sim.max_force=1e300",
                             "sim.max_joint_velocity=1e300",
                             "disturbance.leader=[{kind: constant, amplitude: [1e12, 0, 0], start: 0.1}]"])
    result = simulate(cfg)
    assert result.divergence.step == 200 and result.divergence.time == 0.1
    assert "MuJoCo warning: bad ctrl" in result.divergence.reason and "ACTUATOR 0" in result.divergence.reason
    [batched], _ = run_chunk([cfg.model_dump(mode="json")])
    assert (batched["verdict"], batched["steps"], batched["diverged_at"]) == ("diverged", 201, 0.1)
    assert batched["reason"].startswith("MuJoCo warning: bad ctrl")
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
