"""Model error, sensing and actuation, and input and interruptions that must not break anything."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from twoarm_mj import cli
from twoarm_mj.model.loading import load_config
from twoarm_mj.analysis.metrics import summarize
from twoarm_mj.loop import simulate
from twoarm_mj.model.scene import SceneIndex, build_model
from twoarm_mj.loop.trace import Trace

runner = CliRunner()
DECOUPLED = ["follower.law=decoupled", "sim.duration=2.0"]


def test_exact_knowledge_through_the_controller_model_reproduces_the_plain_run_bit_for_bit():
    plain = load_config(None, ["sim.duration=0.5"])
    scene = json.dumps(plain.scene.model_dump(mode="json"))
    believed = load_config(None, ["sim.duration=0.5", f"controller_model={scene}"])
    assert believed.controller_model == plain.scene
    a, b = simulate(plain).trace.data, simulate(believed).trace.data
    assert a.tobytes() == b.tobytes()
    assert summarize(simulate(believed)).model_mismatch == {}


class AtRest:
    """MuJoCo's terms of a scene at a trace's final state: H, C and planar Jacobians."""

    def __init__(self, cfg, trace):
        self.model = build_model(cfg)
        self.data = mujoco.MjData(self.model)
        self.ix = ix = SceneIndex.of(self.model)
        self.data.qpos[ix.qpos_b], self.data.qpos[ix.qpos_a] = trace["leader_q"][-1], trace["follower_q"][-1]
        mujoco.mj_forward(self.model, self.data)
        self.M = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, self.M)

    def jacobian(self, site, dofs):
        jp, jr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jp, jr, site)
        return np.vstack([jp[:2], jr[2:]])[:, dofs]

    def mobility(self, site, dofs):
        """J H^-1 J^T of an arm at a site."""
        J = self.jacobian(site, dofs)
        return J @ np.linalg.solve(self.M[dofs, dofs], J.T)


def _steady_force_theory(cfg, trace):
    """F at rest = K_pf^-1 K_pp J_g H_b*^-1 (C_b* - C_b*_est), from both models at the final state."""
    plant, belief = AtRest(cfg, trace), AtRest(cfg.model_copy(update={"scene": cfg.controller_model}), trace)
    b = belief.ix.dof_b
    gravity_error = plant.data.qfrc_bias[b] - belief.data.qfrc_bias[b]
    J_g = belief.jacobian(belief.ix.site_grasp, b)
    kpp, kpf = np.array(cfg.controller_model.gripper_stiffness), np.array(cfg.follower.kp)
    return kpp / kpf * (J_g @ np.linalg.solve(belief.M[b, b], gravity_error))


def test_an_object_mass_error_leaves_the_force_theory_predicts():
    finals = {}
    for mass in (0.4, 0.45, 0.6):  # 20 % and 10 % under, 20 % over the true 0.5 kg
        cfg = load_config(None, [*DECOUPLED, f"controller_model={{object: {{mass: {mass}}}}}"])
        trace = simulate(cfg).trace
        predicted = _steady_force_theory(cfg, trace)
        np.testing.assert_allclose(trace["force"][-1], predicted, rtol=0.02, atol=1e-4)
        finals[mass] = trace["force"][-1]
    assert finals[0.4][1] > 0 > finals[0.6][1], "underestimated weight: the follower holds the object up"
    ratio = np.linalg.norm(finals[0.4]) / np.linalg.norm(finals[0.45])
    assert 1.9 < ratio < 2.1, "the error is linear in the mass error"
    exact = simulate(load_config(None, DECOUPLED)).trace["force"][-1]
    assert np.linalg.norm(exact) < 1e-6 < np.linalg.norm(finals[0.45])


def test_a_biased_sensor_shifts_the_regulated_force_as_theory_predicts():
    """Decoupled law at rest with reading F + b. The feed-forward mispredicts the object's
    reaction by J_g H_b*^-1 J_g^T b and the follower's J_a^T (F + b) over-cancels the spring by
    J_a^T b, so K_pf (F + b) = K_pp (J_g H_b*^-1 J_g^T + J_a H_a^-1 J_a^T) b: F is not simply -b."""
    bias = np.array([0.8, -0.6, 0.1])
    cfg = load_config(None, [*DECOUPLED, f"sensing.force_bias={bias.tolist()}"])
    trace = simulate(cfg).trace
    rest = AtRest(cfg, trace)
    gain = np.diag(np.array(cfg.scene.gripper_stiffness) / np.array(cfg.follower.kp))
    A = gain @ (rest.mobility(rest.ix.site_grasp, rest.ix.dof_b) + rest.mobility(rest.ix.site_ee_a, rest.ix.dof_a))
    np.testing.assert_allclose(trace["force"][-1], (A - np.eye(3)) @ bias, atol=2e-3)
    np.testing.assert_allclose(trace["force_meas"][-1], trace["force"][-1] + bias, atol=1e-12)


def test_sensor_noise_is_seeded_and_the_filter_smooths_it():
    noisy = ["sim.duration=0.5", "sensing.force_noise=[0.5, 0.5, 0.05]"]
    a = simulate(load_config(None, [*noisy, "sensing.seed=1"])).trace
    b = simulate(load_config(None, [*noisy, "sensing.seed=1"])).trace
    c = simulate(load_config(None, [*noisy, "sensing.seed=2"])).trace
    assert a.data.tobytes() == b.data.tobytes() and not np.array_equal(a["force_meas"], c["force_meas"])
    raw = np.std(a["force_meas"] - a["force"], axis=0)
    np.testing.assert_allclose(raw, [0.5, 0.5, 0.05], rtol=0.1)
    filt = simulate(load_config(None, [*noisy, "sensing.seed=1", "sensing.filter_tau=0.005"])).trace
    assert (np.std(np.diff(filt["force_meas"], axis=0), axis=0) < 0.3 * np.std(np.diff(a["force_meas"], axis=0), axis=0)).all()
    plain = simulate(load_config(None, ["sim.duration=0.5"])).trace
    assert np.array_equal(plain["force_meas"], plain["force"]), "off by default"


def test_a_longer_control_period_holds_the_torques_and_costs_accuracy_as_a_hold_does():
    from test_laws import second_order_response

    errors = {}
    for period in (0.0005, 0.002):
        cfg = load_config(None, ["follower.law=decoupled", "sim.duration=1.0", f"sim.control_period={period}"])
        trace = simulate(cfg).trace
        assert len(trace) == round(1.0 / period) and np.allclose(np.diff(trace["time"]), period)
        expected = np.stack([second_order_response(f, 60, 900, trace["time"]) for f in (20, 25, 0)], axis=1)
        errors[period] = np.abs(trace["force"] - expected).max()
    assert 3.0 < errors[0.002] / errors[0.0005] < 5.0, errors  # first order in the hold: 4x the period


def test_torque_limits_clip_count_and_stay_off_by_default():
    cfg = load_config(None, ["sim.duration=1.0", "actuation.follower_torque_limit=[100, 60, 12]",
                             "actuation.leader_torque_limit=[100, 50, 12]"])
    trace = simulate(cfg).trace
    assert (np.abs(trace["tau_follower"]) <= [100, 60, 12]).all()
    assert (np.abs(trace["tau_leader"]) <= [100, 50, 12]).all()
    saturated = (trace["sat_leader"] > 0) | (trace["sat_follower"] > 0)
    assert summarize(simulate(cfg)).saturated_steps == saturated.sum() > 0
    assert np.isclose(np.abs(trace["tau_follower"][saturated.argmax()]).max(), 100)
    plain = simulate(load_config(None, ["sim.duration=1.0"])).trace
    assert not plain["sat_leader"].any() and np.abs(plain["tau_follower"]).max() > 100


def test_an_existing_run_folder_is_kept_unless_forced(tmp_path, root):
    out = tmp_path / "r"
    args = ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out), "--set", "sim.duration=0.05",
            "--no-recording"]
    assert runner.invoke(cli.app, args).exit_code == 0
    before = (out / "trace.parquet").read_bytes()
    again = runner.invoke(cli.app, [*args, "--set", "follower.kd=10"])
    assert again.exit_code == 2 and "--force" in again.stderr
    assert (out / "trace.parquet").read_bytes() == before
    forced = runner.invoke(cli.app, [*args, "--set", "follower.kd=10", "--force"])
    assert forced.exit_code == 0 and (out / "trace.parquet").read_bytes() != before


def test_yaml_tags_are_not_executed(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.yaml"
    path.write_text(f"sim: !!python/object/apply:os.system ['touch {marker}']\n")
    res = runner.invoke(cli.app, ["run", str(path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "not valid YAML" in res.stderr and not marker.exists()


def _wait_until_simulating(pid: int) -> None:
    """Imports and set-up take about a second of CPU; past 3 s of CPU the loop is running."""
    psutil = pytest.importorskip("psutil")
    proc, deadline = psutil.Process(pid), time.monotonic() + 60
    while proc.cpu_times().user + proc.cpu_times().system < 3.0:
        assert time.monotonic() < deadline, "the run never got going"
        time.sleep(0.1)


def test_sigint_stops_a_run_cleanly_and_keeps_a_complete_marked_folder(tmp_path, root):
    out = tmp_path / "long"
    proc = subprocess.Popen([sys.executable, "-m", "twoarm_mj", "run", str(root / "configs/fig3_critical.yaml"),
                             "--out", str(out), "--set", "sim.duration=600"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_until_simulating(proc.pid)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["verdict"] == "interrupted" and 0 < summary["steps"] < 1_200_000
    assert len(Trace.read_parquet(out / "trace.parquet")) == summary["steps"]
    assert b"RRF2FOOT" in (out / "recording.rrd").read_bytes()[-16:]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no temporary folders left"


def test_a_diverged_run_folder_is_complete_and_readable(tmp_path, root):
    out = tmp_path / "fig5"
    assert runner.invoke(cli.app, ["run", str(root / "configs/fig5_small_gains.yaml"), "--out", str(out)]).exit_code == 0
    summary = json.loads((out / "summary.json").read_text())
    trace = Trace.read_parquet(out / "trace.parquet")
    assert summary["verdict"] == "diverged" and len(trace) == summary["steps"] and np.isfinite(trace.data).all()
    assert b"RRF2FOOT" in (out / "recording.rrd").read_bytes()[-16:]
