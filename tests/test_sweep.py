"""Batched runs equal single runs; sweep grids, resume and the Dask engine."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

from twoarm_mj import cli
from twoarm_mj.model.loading import load_config
from twoarm_mj.analysis.metrics import summarize
from twoarm_mj.loop import simulate
from twoarm_mj.sweep.engines import run_chunk
from twoarm_mj.sweep.points import expand_points, point_configs
from twoarm_mj.sweep.spec import SweepSpec

runner = CliRunner()


HEAVY = ["scene.links=[{length: 1, mass: 20, inertia: 2}, {length: 1, mass: 20, inertia: 2}, "
         "{length: 0.5, mass: 10, inertia: 1}]", "scene.object.mass=5"]


@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_sweep_point_equals_its_single_run_bit_for_bit(backend):
    """native: the batch runs loop.c's control step, the single run's own code, on the same
    state (MuJoCo's batch is bit-identical to a loop over one MjData per simulation), and the
    streamed metrics make the same comparisons and sums as the trace's. python: the point runs
    through the reference loop, as its single run does. Model error, sensor bias, noise and
    filter, torque limits, another integrator and timing included, in one chunk."""
    sets = [["follower.kd=12", "leader.kd=12"], [], ["follower.kp=100", "follower.kd=20"],  # fig4, fig3, diverging
            HEAVY, ["disturbance.follower=[{kind: noise, amplitude: 2, hold: 0.01}]",
                    "disturbance.leader=[{kind: decay, amplitude: [5, 2, 1], tau: 0.1, start: 0.2}]"],
            ["scene.follower_base.x=3.1", "scene.gripper_stiffness=[150, 150, 60]", "task.move_time=0.6"],
            ["controller_model={object: {mass: 0.4}, gripper_stiffness: [120, 120, 90]}"],
            ["sensing.force_noise=[0.5, 0.5, 0.05]", "sensing.force_bias=[0.3, -0.2, 0]", "sensing.seed=4"],
            ["sensing.force_noise=[0.5, 0.5, 0.05]", "sensing.filter_tau=0.005"],
            ["actuation.follower_torque_limit=[100, 60, 12]", "actuation.leader_torque_limit=[100, 50, 12]"],
            ["sim.integrator=Euler", "sim.control_period=0.001", "follower.law=decoupled", "sim.duration=0.5"]]
    cfgs = [load_config(None, ["sim.duration=0.8", *s, f"sim.backend={backend}"]) for s in sets]
    rows, _ = run_chunk([c.model_dump(mode="json") for c in cfgs], certificates=False)  # the summaries' part
    for cfg, b in zip(cfgs, rows):
        s = summarize(simulate(cfg))
        assert b["backend"] == s.backend == backend
        for name, value in s.to_dict().items():
            if name not in ("wall_time", "stability", "model_mismatch"):
                assert b[name] == value, name
    assert len({b["verdict"] for b in rows}) >= 2, "the points cover more than one regime"


def test_grid_points_are_the_product_of_the_axes_in_order_and_reach_the_configs(tmp_path, root):
    spec = SweepSpec(base=str(root / "configs/fig3_critical.yaml"), set=("sim.duration=0.1",),
                     grid={"follower.kp": [100, 400, 900], "scene.object.mass": {"linspace": [0.5, 1.5, 3]},
                           "leader.kd": [[10, 20, 30]]})
    keys, points = expand_points(spec)
    assert keys == ["follower.kp", "scene.object.mass", "leader.kd"] and len(points) == 9
    assert points[0] == {"follower.kp": 100, "scene.object.mass": 0.5, "leader.kd": [10, 20, 30]}
    assert points[1]["scene.object.mass"] == 1.0 and points[3]["follower.kp"] == 400
    cfgs = point_configs(spec, tmp_path, points)
    assert cfgs[4].follower.kp == (400.0,) * 3 and cfgs[4].scene.object.mass == 1.0
    assert cfgs[8].leader.kd == (10.0, 20.0, 30.0) and cfgs[8].sim.duration == 0.1


def test_random_points_are_seeded_and_inside_their_ranges(root):
    spec = SweepSpec(base=str(root / "configs/fig3_critical.yaml"),
                     random={"samples": 50, "seed": 3, "axes": {"follower.kp": {"uniform": [100, 900]},
                                                                 "scene.object.mass": {"loguniform": [0.1, 10]}}})
    _, a = expand_points(spec)
    _, b = expand_points(spec)
    _, c = expand_points(spec.model_copy(update={"random": spec.random.model_copy(update={"seed": 4})}))
    assert a == b and a != c and len(a) == 50
    kp = np.array([p["follower.kp"] for p in a])
    mass = np.array([p["scene.object.mass"] for p in a])
    assert (100 <= kp).all() and (kp <= 900).all() and (0.1 <= mass).all() and (mass <= 10).all()


def _sweep_file(tmp_path, root, chunk=3, certificates=False):
    """Six points; without certificates unless asked (tests of the sweep's mechanics)."""
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=0.3"],
                                    "grid": {"follower.kp": [100, 900], "follower.kd": [20, 60, 120]},
                                    "chunk": chunk, "certificates": certificates}, sort_keys=False))
    return path


def _results(path):
    return pq.read_table(path / "results.parquet").drop(["wall_time"])


def test_sweep_writes_results_and_map_and_resume_runs_only_what_is_missing(tmp_path, root):
    sweep = _sweep_file(tmp_path, root)
    out = tmp_path / "out"
    res = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out)])
    assert res.exit_code == 0, res.output
    table = _results(out)
    assert table.num_rows == 6 and table.column("point").to_pylist() == list(range(6))
    assert table.column("follower_kp").to_pylist() == [100.0] * 3 + [900.0] * 3
    assert set(table.column("verdict").to_pylist()) <= {"converged", "bounded", "diverged"}
    assert (out / "map.png").stat().st_size > 10_000
    # a second run into the same folder must not overwrite it
    again = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out)])
    assert again.exit_code == 2 and "--resume" in again.stderr
    # lose a chunk, as an interrupted sweep would, and resume
    (out / "chunks" / "chunk-00001.parquet").unlink()
    resumed = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(out), "--resume"])
    assert resumed.exit_code == 0 and "3 run in" in resumed.stdout
    assert _results(out).equals(table)


def test_decimated_traces_only_when_asked_and_equal_to_the_single_run(tmp_path, root):
    sweep = tmp_path / "t.yaml"
    sweep.write_text(yaml.safe_dump({"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=0.2"],
                                     "grid": {"follower.kd": [30, 60]}, "trace_every": 50}, sort_keys=False))
    assert runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(tmp_path / "o")]).exit_code == 0
    traces = pq.read_table(tmp_path / "o" / "traces" / "chunk-00000.parquet")
    assert traces.num_rows == 2 * 8  # 400 steps, every 50th, two points
    one = traces.filter(pc.equal(traces.column("point"), 1))
    single = simulate(load_config(root / "configs/fig3_critical.yaml", ["sim.duration=0.2", "follower.kd=60"])).trace
    np.testing.assert_allclose(one.column("force_y").to_numpy(), single["force_y"][::50], rtol=1e-9, atol=1e-12)
    _sweep_file(tmp_path, root)
    plain = runner.invoke(cli.app, ["sweep", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "p")])
    assert plain.exit_code == 0 and not (tmp_path / "p" / "traces").exists()


def test_the_dask_engine_gives_the_local_engines_results(tmp_path, root):
    pytest.importorskip("dask.distributed")
    sweep = _sweep_file(tmp_path, root, chunk=2, certificates=True)  # the certificates' columns too
    for engine in ("local", "dask"):
        res = runner.invoke(cli.app, ["sweep", str(sweep), "--out", str(tmp_path / engine), "--engine", engine])
        assert res.exit_code == 0, res.output
    assert _results(tmp_path / "dask").equals(_results(tmp_path / "local"))
    certified = _results(tmp_path / "local").column("sdp_certified").to_pylist()
    assert set(certified) <= {True, False} and True in certified, "every row carries the SDP's verdict"


@pytest.mark.parametrize("content,message", [
    ({"base": "x.yaml", "grid": {"follower.kp": [1]}, "random": {"samples": 2, "axes": {}}}, "exactly one of grid or random"),
    ({"base": "BASE", "grid": {"follower.kpp": [1, 2]}}, "follower.kpp: unknown key (did you mean 'kp'?)"),
    ({"base": "BASE", "grid": {"follower.kp": [-1]}}, "point 0 ({'follower.kp': -1})"),
    ({"base": "BASE", "gird": {"follower.kp": [1]}}, "gird: unknown key"),
    ({"base": "BASE", "grid": {"follower.kp": {"linspace": [1, 2]}}}, "linspace needs [start, stop, count]"),
])
def test_bad_sweep_files_exit_2_with_the_problem(tmp_path, root, content, message):
    content = json.loads(json.dumps(content).replace("BASE", str(root / "configs/fig3_critical.yaml")))
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(content))
    res = runner.invoke(cli.app, ["sweep", str(path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert message in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "o").exists()


def test_streamed_certificate_checks_equal_the_single_run_analysis():
    """The compiled batch streams V = z^T P z's maximum; a single run reads it from its trace."""
    from twoarm_mj.analysis.evaluate import evaluate
    from twoarm_mj.sweep.engines import ROW_FIELDS

    sets = [["follower.law=decoupled", *HEAVY], ["follower.law=decoupled", *HEAVY,
                                                 "disturbance.leader=[{kind: sine, amplitude: [5, 2, 1], frequency: 2}]"],
            ["leader.kd=30", "follower.kd=30"]]
    cfgs = [load_config(None, [*s, "sim.duration=0.8"]) for s in sets]
    rows, _ = run_chunk([c.model_dump(mode="json") for c in cfgs])
    for cfg, row in zip(cfgs, rows):
        assert row["backend"] == "native" and row["sdp_max_level"] is not None
        stab = evaluate(simulate(cfg)).stability
        assert math.isclose(row["sdp_max_level"], stab["sdp"]["max_level"], rel_tol=1e-9)
        for column, section, key in ROW_FIELDS:
            value = stab[section][key]
            if isinstance(value, float):
                assert math.isclose(row[column], value, rel_tol=1e-9) if math.isfinite(value) else row[column] is None
            else:
                assert row[column] == value, column
    names = [c.lower() for c in rows[0]]
    assert len(names) == len(set(names)), "no two columns differ only in case (DuckDB folds them)"


def test_the_euler_preset_keeps_the_gain_sweeps_verdicts_and_settling_times(tmp_path, root):
    """README, Performance: on sweeps/gains.yaml Euler gives RK4's verdict at 1023 of 1024 points
    (the one apart, kp 332, kd 85, sits on the bounded/diverged boundary) and force settling
    times within 1 ms at the median, 9.7 ms at the 95th percentile (187 ms at most). Held here
    on a regular 8 x 4 sub-grid of it."""
    grid = {"follower.kp": np.linspace(100, 2500, 32)[::4].tolist(), "follower.kd": np.linspace(5, 160, 32)[::8].tolist()}
    tables = {}
    for integrator in ("RK4", "Euler"):
        spec = {"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=2.0"], "grid": grid,
                "chunk": 32, "certificates": False, **({"integrator": integrator} if integrator != "RK4" else {})}
        (tmp_path / f"{integrator}.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
        res = CliRunner().invoke(cli.app, ["sweep", str(tmp_path / f"{integrator}.yaml"), "--out",
                                           str(tmp_path / integrator)])
        assert res.exit_code == 0, res.output
        tables[integrator] = pq.read_table(tmp_path / integrator / "results.parquet").to_pydict()
    rk4, euler = tables["RK4"], tables["Euler"]
    assert len(rk4["verdict"]) == 32 and {"converged", "diverged"} <= set(rk4["verdict"])
    assert euler["verdict"] == rk4["verdict"]
    settled = [(a, b) for a, b in zip(rk4["settling_time_force"], euler["settling_time_force"]) if a is not None]
    assert all(b is not None for _, b in settled)
    gaps = np.array([abs(a - b) for a, b in settled])  # the lightly damped points differ most (kd 5: ~0.1 s)
    assert np.median(gaps) < 0.005 and gaps.max() < 0.25, gaps
    from twoarm_mj.sweep.runner import Sweep

    assert {c.sim.integrator.value for c in Sweep(tmp_path / "Euler.yaml", tmp_path / "x").configs(0)} == {"Euler"}


def test_points_are_made_lazily_in_the_grid_order_and_a_sweep_holds_no_config_per_point(tmp_path, root):
    import itertools
    import tracemalloc

    from twoarm_mj.sweep.points import Points
    from twoarm_mj.sweep.runner import Sweep

    spec = SweepSpec(base="x", grid={"follower.kp": [1, 2, 3], "scene.object.mass": [0.5, 0.6], "leader.kd": [7, 8]})
    points = Points(spec)
    assert [points[i] for i in range(len(points))] == \
        [dict(zip(points.keys, combo)) for combo in itertools.product([1, 2, 3], [0.5, 0.6], [7, 8])]
    sweep = tmp_path / "big.yaml"
    sweep.write_text(yaml.safe_dump({"base": str(root / "configs/fig3_critical.yaml"),
                                     "grid": {"follower.kp": {"linspace": [100, 2500, 64]},
                                              "follower.kd": {"linspace": [5, 160, 64]}}, "chunk": 256}))
    tracemalloc.start()
    sw = Sweep(sweep, tmp_path / "o")  # 4096 points, every one validated
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(sw.points) == 4096 and peak < 8 * 2**20, f"{peak / 2**20:.0f} MB"  # a Config each: ~100 MB
    chunk, i = sw.configs(15), 15 * 256 + 5
    assert len(chunk) == 256 and chunk[5] == load_config(root / "configs/fig3_critical.yaml", [
        f"follower.kp={sw.points[i]['follower.kp']}", f"follower.kd={sw.points[i]['follower.kd']}"])


def test_points_that_share_a_scene_share_its_compiled_model_and_others_do_not():
    from twoarm_mj.loop.params import LoopParams

    a, b = (LoopParams(load_config(None, [f"follower.kp={kp}"]), share_model=True) for kp in (400, 900))
    c = LoopParams(load_config(None, ["scene.object.mass=0.7"]), share_model=True)
    assert a.model is b.model and c.model is not a.model
    single = LoopParams(load_config(None, ["follower.kp=400"]))  # a single run's model is its own
    assert single.model is not a.model
    assert c.model.body("object").mass[0] == pytest.approx(0.7) and a.model.body("object").mass[0] == pytest.approx(0.5)
    own = LoopParams(load_config(None, ["follower.law=user_laws:MyDecoupled", "follower.params={kp: 900, kd: 60}"]),
                     share_model=True)  # a law of your own: a model of its own
    assert own.model is not a.model


def test_overlapping_axes_do_not_change_each_other_and_a_yaml_date_in_the_base_is_kept(tmp_path, root):
    from twoarm_mj.sweep.runner import Sweep

    (tmp_path / "s.yaml").write_text(yaml.safe_dump({
        "base": str(root / "configs/fig3_critical.yaml"),
        "grid": {"task.object_goal": [[1.8, 0.0, 0.0]], "task.object_goal.1": [0.01, 0.02, 0.03]}}, sort_keys=False))
    sw = Sweep(tmp_path / "s.yaml", tmp_path / "o")
    configs = sw.configs(0)
    assert [c.task.object_goal[1] for c in configs] == [0.01, 0.02, 0.03]
    assert [sw.points[i]["task.object_goal"] for i in range(3)] == [[1.8, 0.0, 0.0]] * 3  # the axis itself unchanged
    base = tmp_path / "base.yaml"
    base.write_text((root / "examples/integral_force.yaml").read_text() + "  \n")
    data = yaml.safe_load(base.read_text())
    data["follower"]["params"]["note"] = "x"
    text = yaml.safe_dump(data).replace("note: x", "note: 2024-01-01")  # YAML reads a date object
    base.write_text(text)
    (tmp_path / "d.yaml").write_text(yaml.safe_dump({"base": str(base), "grid": {"sim.duration": [0.1]}}))
    with pytest.raises(Exception) as info:  # the law does not take `note`: the sweep says so, as run does
        Sweep(tmp_path / "d.yaml", tmp_path / "o2")
    assert type(info.value).__name__ == "ConfigError" and "note" in str(info.value.problems)
