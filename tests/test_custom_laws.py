"""A law of a researcher's own runs everywhere a built-in one does, and a bad one is reported clearly."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

from twoarm_mj import cli, load_config, simulate, summarize
from twoarm_mj.sweep.engines import run_chunk

runner = CliRunner()
IMPEDANCE = "examples.impedance_follower:ImpedanceFollower"
INTEGRAL = "examples.integral_force:IntegralForce"


@pytest.fixture(autouse=True)
def at_root(root, monkeypatch):
    monkeypatch.chdir(root)  # the examples are imported as python -m would, from the working folder


def test_the_examples_run_through_run_and_write_a_complete_folder(tmp_path):
    for name in ("impedance_follower", "integral_force"):
        out = tmp_path / name
        res = runner.invoke(cli.app, ["run", f"examples/{name}.yaml", "--out", str(out)])
        assert res.exit_code == 0, res.output
        summary = json.loads((out / "summary.json").read_text())
        assert summary["verdict"] == "converged" and summary["backend"] == "python"
        stab = summary["stability"]
        if name == "integral_force":  # a law with a state of its own: Q is not a function of (t, X, Y)
            assert stab["applies"] is False and "keeps a state of its own" in stab["reason"]
        else:  # a stateless law of your own gets both certificates, by finite differences
            assert {"paper", "sdp"} <= stab.keys() and "along_run" not in stab
            assert stab["paper"]["holds"] is False and isinstance(stab["sdp"]["certified"], bool)
        assert (out / "recording.rrd").stat().st_size > 100_000


def test_integral_action_removes_the_offset_a_constant_disturbance_leaves_the_paper_law():
    cfg = load_config("examples/integral_force.yaml")
    paper = summarize(simulate(load_config("examples/integral_force.yaml",
                                           ["follower.law=paper", "follower.params={}"])))
    integral = summarize(simulate(cfg))
    assert paper.verdict == "bounded" and 1.0 < paper.final_force_norm < 2.0
    assert integral.verdict == "converged" and integral.final_force_norm < 0.01


def test_a_law_keeps_its_own_state_and_starts_it_afresh_every_run():
    from user_laws import CountingLeader

    cfg = load_config("examples/integral_force.yaml", ["leader.law=user_laws:CountingLeader", "sim.duration=0.2"])
    before = CountingLeader.resets
    a, b = simulate(cfg).trace.data, simulate(cfg).trace.data
    assert CountingLeader.resets == before + 2
    assert a.tobytes() == b.tobytes(), "a rerun is bit-identical: the integral restarts at zero"
    builtin = simulate(load_config("examples/integral_force.yaml", ["sim.duration=0.2"])).trace.data
    np.testing.assert_allclose(a, builtin, rtol=1e-9, atol=1e-9)  # CountingLeader is Eq. 8 with Fig. 3's gains


def test_figures_draws_the_papers_four_regimes_with_a_law_of_your_own(tmp_path):
    res = runner.invoke(cli.app, ["figures", "--out", str(tmp_path / "f"), "--runs", str(tmp_path / "runs"),
                                  "--set", f"follower.law={IMPEDANCE}", "--set", "sim.duration=0.3"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (tmp_path / "f").glob("*.png")) == [
        "compare.png", "fig2.png", "fig3.png", "fig4.png", "fig5.png"]
    folders = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert len(folders) == 4 and all("-" in f for f in folders), "overridden runs get folders of their own"
    law = {json.loads((tmp_path / "runs" / f / "summary.json").read_text())["law"] for f in folders}
    assert law == {IMPEDANCE}


def test_analyze_says_which_parts_apply_to_a_law_of_your_own(tmp_path):
    res = runner.invoke(cli.app, ["analyze", "examples/impedance_follower.yaml", "--runs", str(tmp_path),
                                  "--set", "sim.duration=0.5"])
    assert res.exit_code == 0, res.output
    assert "the semidefinite certificate" in res.stdout and "the paper's test" in res.stdout
    assert "along this run" not in res.stdout, "the along-run diagnostic needs a built-in law's closed loop"
    assert "whatever the law: for a law of your own they only split the error system" in res.stdout
    res = runner.invoke(cli.app, ["analyze", "examples/integral_force.yaml", "--runs", str(tmp_path),
                                  "--set", "sim.duration=0.5"])
    assert res.exit_code == 0, res.output
    assert "not applied" in res.stdout and "keeps a state of its own" in res.stdout and "verdict" in res.stdout
    assert "semidefinite" not in res.stdout


@pytest.mark.parametrize("engine", ["local", "dask"])
def test_a_64_point_sweep_of_a_law_of_your_own(tmp_path, root, engine):
    if engine == "dask":
        pytest.importorskip("dask.distributed")
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({
        "base": str(root / "examples/integral_force.yaml"), "set": ["sim.duration=0.05"], "chunk": 16,
        "grid": {"follower.params.ki": [0, 500, 1000, 2000], "follower.params.kd": {"linspace": [20, 80, 16]}}}))
    res = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(tmp_path / "o"), "--engine", engine])
    assert res.exit_code == 0, res.output
    table = pq.read_table(tmp_path / "o" / "results.parquet")
    assert table.num_rows == 64 and set(table.column("backend").to_pylist()) == {"python"}
    assert set(table.column("law").to_pylist()) == {INTEGRAL}
    # a point of the sweep is its single run
    single = summarize(simulate(load_config("examples/integral_force.yaml",
                                            ["sim.duration=0.05", "follower.params.ki=2000", "follower.params.kd=80"])))
    row = table.slice(63, 1).to_pylist()[0]
    assert (row["max_force_norm"], row["final_force_norm"]) == (single.max_force_norm, single.final_force_norm)


BAD = [
    (["follower.law=nowhere.at_all:Law"], "follower.law: got 'nowhere.at_all:Law'; module 'nowhere.at_all' cannot be imported"),
    (["follower.law=user_laws:Missing"], "follower.law: got 'user_laws:Missing'; module 'user_laws' has no 'Missing'"),
    (["follower.law=user_laws:NoTorque"], "follower.law: got 'user_laws:NoTorque'; it has no torque(step) method"),
    (["follower.law=user_laws:Strict"], "follower.params: missing a required argument: 'gain'"),
    (["follower.law=user_laws:Strict", "follower.params={gain: 1, gian: 2}"], "follower.params: got an unexpected keyword"),
    (["follower.law=user_laws:Strict", "follower.params={gain: -1}"], "raised ValueError: gain must be > 0"),
    (["follower.law=not a reference"], "follower.law: got 'not a reference'"),
    (["follower.params={gain: 1}"], "follower.params: got ['gain']; the built-in law 'paper' takes no params"),
    (["follower.law=user_laws:Strict", "follower.params={gain: 1}", "sim.backend=native"],
     "sim.backend: got native; the compiled loop runs only the built-in laws"),
    (["follower.law=user_laws:WrongShape"], "follower.law: user_laws:WrongShape.torque returned shape (2,) at step 0"),
]


@pytest.mark.parametrize("sets,message", BAD, ids=[m.split(";")[0][:40] for _, m in BAD])
def test_a_bad_law_is_bad_input_naming_the_key_the_value_and_what_was_expected(tmp_path, sets, message):
    out = tmp_path / "never"
    args = ["run", "configs/fig3_critical.yaml", "--out", str(out), "--set", "sim.duration=0.05"]
    res = runner.invoke(cli.app, [*args, *[a for s in sets for a in ("--set", s)]])
    assert res.exit_code == 2, res.output
    assert message in res.stderr and "Traceback" not in res.stderr
    assert not out.exists()


def test_a_non_finite_torque_is_a_divergence_naming_the_law():
    result = simulate(load_config(None, ["follower.law=user_laws:NonFiniteAfter", "sim.duration=0.2"]))
    assert result.divergence is not None and abs(result.divergence.time - 0.05) < 1e-9
    assert "non-finite torque" in result.divergence.reason and "user_laws:NonFiniteAfter" in result.divergence.reason
    assert "leader.law" not in result.divergence.reason  # the leader's law gave finite torques: it is not blamed


def test_a_non_finite_torque_names_the_law_that_gave_it_the_leaders_first():
    from twoarm_mj.loop.divergence import Code, check, reason

    cfg = load_config(None, ["follower.law=user_laws:NonFiniteAfter"])
    ok, nan = np.zeros(3), np.array([0.0, np.nan, 0.0])
    args = (np.zeros(6), np.zeros(6), np.zeros(3))
    limits = (1.0, 1.0, 1e3, 1e3, 1e-3)
    codes = {who: check(*args, *taus, *limits) for who, taus in
             {"leader": (nan, ok), "follower": (ok, nan), "both": (nan, nan), "neither": (ok, ok)}.items()}
    assert codes["neither"] == (0, 0.0) and {c for c, _ in codes.values() if c} == {Code.BAD_TORQUE}
    texts = {who: reason(code, value, cfg) for who, (code, value) in codes.items() if code}
    assert "leader.law computed_torque" in texts["leader"] and "follower.law" not in texts["leader"]
    assert "follower.law user_laws:NonFiniteAfter" in texts["follower"] and "leader.law" not in texts["follower"]
    assert texts["both"] == texts["leader"]  # a follower law may pass the leader's torque on (decoupled does)


def test_an_exception_in_a_law_exits_1_naming_the_law_the_step_and_the_line(tmp_path):
    res = runner.invoke(cli.app, ["run", "configs/fig3_critical.yaml", "--out", str(tmp_path / "r"),
                                  "--set", "follower.law=user_laws:Raises", "--set", "sim.duration=0.05"])
    assert res.exit_code == 1
    assert "follower.law user_laws:Raises raised ZeroDivisionError: a bug in my law at step 10" in res.stderr
    assert "user_laws.py:" in res.stderr and not (tmp_path / "r").exists()


def test_run_chunk_runs_a_law_of_your_own_and_a_built_in_side_by_side():
    cfgs = [load_config(None, ["sim.duration=0.05", *s]) for s in ([], [f"follower.law={IMPEDANCE}"])]
    rows, _ = run_chunk([c.model_dump(mode="json") for c in cfgs])
    assert [r["backend"] for r in rows] == ["native", "python"]
    assert [r["law"] for r in rows] == ["paper", IMPEDANCE]
