"""The CLI as a user meets it: the run folder, --set, and clear exit-2 errors for bad input."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

from twoarm_mj import cli
from twoarm_mj.model.loading import load_config
from twoarm_mj.loop.trace import COLUMNS, Trace

runner = CliRunner()
SHORT = ["--set", "sim.duration=0.3"]


def invoke(*args):
    return runner.invoke(cli.app, [str(a) for a in args])


def read_rrd_series(path, entity):
    """(sim_time ns, values (n, k)) of one scalar entity of an .rrd file."""
    from rerun.chunk import RrdReader

    times, values = [], []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if "Scalars:scalars" not in batch.schema.names:
            continue
        times.append(batch.column("sim_time").cast("int64").to_numpy())
        values.append(np.array(batch.column("Scalars:scalars").to_pylist()))
    order = np.argsort(np.concatenate(times), kind="stable")
    return np.concatenate(times)[order], np.concatenate(values)[order]


def test_run_writes_a_complete_run_folder(tmp_path, root):
    out = tmp_path / "fig3"
    res = invoke("run", root / "configs/fig3_critical.yaml", "--out", out, *SHORT)
    assert res.exit_code == 0, res.output
    assert "verdict" in res.stdout
    names = pq.read_schema(out / "trace.parquet").names
    assert set(COLUMNS) <= set(names) and "step" in names
    trace = Trace.read_parquet(out / "trace.parquet")
    summary = json.loads((out / "summary.json").read_text())
    for key in ("verdict", "diverged_at", "reason", "steps", "max_force_norm", "final_force_norm",
                "settling_time_force", "settling_time_position", "max_tracking_error"):
        assert key in summary
    assert summary["steps"] == len(trace) == 600
    assert summary["max_force_norm"] == pytest.approx(np.linalg.norm(trace["force"], axis=1).max())
    # config.yaml is the fully resolved config and reproduces the run's config exactly
    resolved = load_config(out / "config.yaml")
    assert resolved == load_config(root / "configs/fig3_critical.yaml", ["sim.duration=0.3"])
    # the recording holds the same forces and errors, sample for sample, on integer-ns time
    for entity, group in (("/force/F", "force"), ("/error/E", "error")):
        t_ns, values = read_rrd_series(out / "recording.rrd", entity)
        np.testing.assert_array_equal(t_ns, np.arange(len(trace)) * 500_000)
        np.testing.assert_array_equal(values, trace[group])
    assert not list(tmp_path.glob(".*tmp*")), "no temporary files left behind"


def test_set_overrides_apply_in_order(tmp_path, root):
    out = tmp_path / "r"
    res = invoke("run", root / "configs/fig3_critical.yaml", "--out", out, *SHORT,
                 "--set", "follower.law=decoupled", "--set", "follower.kp=[49,64,36]",
                 "--set", "follower.kp.2=81", "--no-recording")
    assert res.exit_code == 0, res.output
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["follower"]["law"] == "decoupled"
    assert cfg["follower"]["kp"] == [49.0, 64.0, 81.0]
    assert not (out / "recording.rrd").exists()


def test_a_diverged_run_still_exits_zero_and_says_so(tmp_path, root):
    out = tmp_path / "fig5"
    res = invoke("run", root / "configs/fig5_small_gains.yaml", "--out", out, "--no-recording")
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["verdict"] == "diverged" and summary["diverged_at"] > 0
    assert "diverged" in res.stdout


BAD = [
    (["--set", "sim.timstep=0.001"], "sim.timstep: unknown key (did you mean 'timestep'?)"),
    (["--set", "follower.law=fast"], "follower.law: got 'fast'; must be one of paper, decoupled, or package.module:Name"),
    (["--set", "follower.kp=[1,2]"], "follower.kp: got [1, 2]; expected 3 values, got 2"),
    (["--set", "scene.object.mass=-1"], "scene.object.mass: got -1; must be greater than 0"),
    (["--set", "scene.links.1.inertia=0"], "scene.links.1.inertia: got 0; must be greater than 0"),
    (["--set", "sim.duration=abc"], "sim.duration: got 'abc'"),
    (["--set", "sim.duration=yes"], "sim.duration: got True; a number is required"),
    (["--set", "task.object_goal=[5,0,0]"], "task.object_goal: got [5.0, 0.0, 0.0]; out of the leader"),
    (["--set", "scene.gripper_stiffness=[100,50,10]"], "scene.gripper_stiffness: got [100, 50, 10]; k_x must equal k_y"),
    (["--set", "novalue"], "--set 'novalue': expected KEY=VALUE"),
    (["--set", "sim.timestep=[1"], "--set sim.timestep: value '[1' is not valid YAML"),
    (["--set", "sim.timestep=4"], "sim.duration: got 3.0; shorter than one step"),
]


@pytest.mark.parametrize("extra,message", BAD, ids=[m.split(":")[0] for _, m in BAD])
def test_bad_input_exits_2_with_one_clear_line_and_writes_nothing(tmp_path, root, extra, message):
    out = tmp_path / "never"
    res = invoke("run", root / "configs/fig3_critical.yaml", "--out", out, *extra)
    assert res.exit_code == 2
    assert f"error: {message}" in res.stderr
    assert "Traceback" not in res.output + res.stderr
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize("content,message", [
    (None, "config: file"),
    ("sim: [1,\n", "is not valid YAML"),
    ("- 1\n", "must hold a mapping of sections"),
    ("sim:\n  timestep: 0.001\nplot: true\n", "plot: unknown key"),
])
def test_missing_or_malformed_config_files_exit_2(tmp_path, content, message):
    path = tmp_path / "c.yaml"
    if content is not None:
        path.write_text(content)
    res = invoke("run", path, "--out", tmp_path / "out")
    assert res.exit_code == 2 and message in res.stderr
    assert "Traceback" not in res.stderr and not (tmp_path / "out").exists()


def test_an_internal_error_exits_1_without_a_traceback(tmp_path, root, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("simulated failure")

    monkeypatch.setattr("twoarm_mj.loop.Simulation.run", boom)
    res = invoke("run", root / "configs/fig3_critical.yaml", "--out", tmp_path / "x")
    assert res.exit_code == 1
    assert "internal error: RuntimeError: simulated failure" in res.stderr
    assert "Traceback" not in res.stderr and not (tmp_path / "x").exists()


def test_analyze_prints_both_certificates_with_their_regions_and_the_summary_has_them(tmp_path, root):
    res = invoke("analyze", root / "configs/fig3_critical.yaml", "--runs", tmp_path)
    assert res.exit_code == 0, res.output
    for text in ("Lambda_2", "region", "the linear bound already fails", "lambda_2, SI", "best units", "no units certify",
                 "along this run", "never a certificate", "the semidefinite certificate", "decay rate", "agree"):
        assert text in res.stdout, text
    stab = json.loads((tmp_path / "fig3_critical" / "summary.json").read_text())["stability"]
    paper, sdp = stab["paper"], stab["sdp"]
    # Fig. 3: the paper's test fails in SI and in every choice of units; the SDP proves local stability
    assert not paper["holds"] and not paper["best_holds"] and paper["no_units_bound"] >= 1
    assert paper["lambda_2"] > paper["threshold"] and paper["predicted"].startswith("none")
    assert sdp["certified"] and sdp["decay_rate"] > 0 and sdp["samples"] >= 2
    assert stab["along_run"]["lambda_2_along_run"] < paper["lambda_2"], "the along-run ratio is a lower bound"
    # the same analysis from the run folder, without simulating again
    again = invoke("analyze", tmp_path / "fig3_critical")
    assert again.exit_code == 0 and f"decay rate {sdp['decay_rate']:.4g}" in again.stdout


def test_analyze_computes_the_certificates_a_run_was_made_without(tmp_path, root):
    made = invoke("run", root / "configs/fig3_critical.yaml", "--out", tmp_path / "fig3_critical", "--no-recording",
                  "--no-certificates")
    assert made.exit_code == 0, made.output
    assert json.loads((tmp_path / "fig3_critical" / "summary.json").read_text())["stability"]["applies"] is False
    for target in (tmp_path / "fig3_critical", root / "configs/fig3_critical.yaml"):
        res = invoke("analyze", target, "--runs", tmp_path)
        assert res.exit_code == 0, res.output
        assert "asked for without them" not in res.stdout and "decay rate 1.2" in res.stdout, res.stdout
        assert "run: simulated" not in res.stdout  # the run's own trace, not a new run
    # a diverged run's verdict is kept: no certificate is claimed for it
    invoke("run", root / "configs/fig5_small_gains.yaml", "--out", tmp_path / "fig5", "--no-recording",
           "--no-certificates")
    res = invoke("analyze", tmp_path / "fig5")
    assert res.exit_code == 0 and "diverged" in res.stdout and "asked for without them" not in res.stdout
    refused = invoke("analyze", tmp_path / "fig5", "--set", "sim.duration=1")  # not silently ignored
    assert refused.exit_code == 2 and "--set: a run folder's config is the one it ran" in refused.stderr


def test_analyze_of_an_interrupted_run_made_without_certificates_checks_nothing(tmp_path, root):
    from twoarm_mj.io.rundir import RunFolder
    from twoarm_mj.loop import Simulation
    from twoarm_mj.model.loading import load_config

    sim = Simulation(load_config(root / "configs/fig3_critical.yaml", ["sim.duration=100"]))
    calls = []
    with RunFolder(tmp_path / "cut", force=False, recording=False, certificates=False) as folder:
        folder.finish(sim.run(stop_requested=lambda: calls.append(1) or len(calls) > 1))  # Ctrl-C, 2nd window
    assert json.loads((tmp_path / "cut" / "summary.json").read_text())["verdict"] == "interrupted"
    res = invoke("analyze", tmp_path / "cut")
    assert res.exit_code == 0, res.output
    assert "not computed: the run was interrupted" in res.stdout
