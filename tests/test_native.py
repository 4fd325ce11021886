"""The compiled loop (twoarm_mj/loop/native/loop.c) against the reference loop it follows."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from twoarm_mj import cli
from twoarm_mj.errors import UserFacingError
from twoarm_mj.loop import Simulation, simulation
from twoarm_mj.loop.native import build, layout
from twoarm_mj.model.loading import load_config
from twoarm_mj.model.scene import build_model
from twoarm_mj.sweep.engines import run_chunk

HEAVY = ["scene.links=[{length: 1, mass: 20, inertia: 2}, {length: 1, mass: 20, inertia: 2}, "
         "{length: 0.5, mass: 10, inertia: 1}]", "scene.object.mass=5"]

# every feature the loop has: both laws, a divergence, disturbances, a controllers' model,
# sensor bias, noise and filter, torque limits, a control period over several timesteps, and
# the other integrators
BLOWUP = 20  # a diverging run's last steps, where its growth amplifies rounding beyond 1e-10

CASES = {
    "fig3": ["sim.duration=0.6"],
    "fig5 diverges": ["leader.kp=100", "follower.kp=100", "leader.kd=20", "follower.kd=20"],
    "decoupled, disturbed": ["follower.law=decoupled", *HEAVY, "sim.duration=0.6",
                             "disturbance.follower=[{kind: noise, amplitude: 2, hold: 0.01}]",
                             "disturbance.leader=[{kind: decay, amplitude: [5, 2, 1], tau: 0.1, start: 0.2}]"],
    "controller model": ["controller_model={object: {mass: 0.4}, gripper_stiffness: [120, 120, 90]}",
                         "sim.duration=0.6"],
    "sensing": ["sensing.force_noise=[0.5, 0.5, 0.05]", "sensing.force_bias=[0.3, -0.2, 0]",
                "sensing.filter_tau=0.005", "sim.duration=0.6"],
    "torque limits": ["actuation.follower_torque_limit=[100, 60, 12]",
                      "actuation.leader_torque_limit=[100, 50, 12]", "sim.duration=0.6"],
    "Euler, held torques": ["sim.integrator=Euler", "sim.control_period=0.002", "follower.law=decoupled",
                            "sim.duration=0.6"],
    "implicitfast": ["sim.integrator=implicitfast", "sim.duration=0.6"],
}


def _pair(sets: list[str]):
    out = {}
    for backend in ("python", "native"):
        out[backend] = Simulation(load_config(None, [*sets, f"sim.backend={backend}"])).run()
    return out["python"], out["native"]


@pytest.mark.parametrize("integrator", ["RK4", "Euler", "implicitfast"])
def test_the_split_step_is_mj_step_bit_for_bit(integrator):
    # loop.c runs mj_step's stages itself, so that the laws read the position and velocity
    # stages the step then reuses; this must be mj_step exactly, for every integrator
    cfg = load_config(None, [f"sim.integrator={integrator}"])
    model = build_model(cfg)
    ours, ref = mujoco.MjData(model), mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for d in (ours, ref):
        d.qpos[:] = [0.3, -0.4, 0.2, -0.5, 0.6, 0.1]
    lib = build.load()
    for _ in range(200):
        ours.ctrl[:] = ref.ctrl[:] = rng.normal(0, 20, model.nu)
        lib.tm_split_step(model._address, ours._address)
        mujoco.mj_step(model, ref)
    assert ours.time == ref.time
    assert np.array_equal(ours.qpos, ref.qpos) and np.array_equal(ours.qvel, ref.qvel)
    assert np.array_equal(ours.qacc, ref.qacc)


@pytest.mark.parametrize("case", CASES)
def test_the_native_loop_gives_the_python_loops_trace(case):
    py, nat = _pair(CASES[case])
    assert (py.backend, nat.backend) == ("python", "native")
    assert len(py.trace) == len(nat.trace)
    assert (py.divergence is None) == (nat.divergence is None)
    a, b = py.trace.data, nat.trace.data
    if py.divergence is not None:
        # the same check stops both loops at the same step; its figure may differ, since over a
        # run's last BLOWUP steps its growth (x 1e6 in 10 steps for fig5) amplifies rounding
        assert py.divergence.step == nat.divergence.step
        assert py.divergence.reason.split(" ")[:2] == nat.divergence.reason.split(" ")[:2]
        a, b = a[:-BLOWUP], b[:-BLOWUP]
    assert np.array_equal(np.isnan(a), np.isnan(b))
    # C and numpy round sums differently; over a run that stays below 1e-11 of each column
    assert np.allclose(a, b, rtol=1e-9, atol=1e-9, equal_nan=True)
    scale = np.maximum(np.nanmax(np.abs(a), axis=0), 1.0)
    assert np.nanmax(np.abs(a - b) / scale) < 1e-10


def test_the_native_loop_keeps_the_python_loops_saturation_counts():
    py, nat = _pair(CASES["torque limits"])
    for name in ("sat_leader", "sat_follower"):
        assert np.array_equal(py.trace[name], nat.trace[name])
    assert py.trace["sat_follower"].sum() > 0, "the limits are reached"


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the reference law overflows on purpose
def test_both_loops_stop_a_non_finite_torque_naming_the_law_that_gave_it():
    runs = {backend: Simulation(load_config("configs/fig3_critical.yaml", [
        "follower.kp=1e308", "sim.duration=0.05", f"sim.backend={backend}"])).run() for backend in ("native", "python")}
    assert runs["native"].backend == "native"
    native, python = (runs[b].divergence for b in ("native", "python"))
    assert native == python and native.reason.startswith("non-finite torque from follower.law paper")


def test_a_compiled_chunk_gives_the_reference_loops_rows_and_traces():
    sets = [CASES[c] for c in ("fig3", "fig5 diverges", "controller model", "sensing", "torque limits",
                               "decoupled, disturbed", "Euler, held torques")]
    sets += [["follower.law=decoupled", *HEAVY, "sim.duration=0.6"]]
    out = {}
    for backend in ("python", "native"):
        cfgs = [load_config(None, [*s, "sim.duration=0.6", f"sim.backend={backend}"]) for s in sets]
        out[backend] = run_chunk([c.model_dump(mode="json") for c in cfgs], trace_every=40)
    (rows_p, tr_p), (rows_n, tr_n) = out["python"], out["native"]
    verdicts = set()
    for p, n in zip(rows_p, rows_n):
        assert (p["backend"], n["backend"]) == ("python", "native")
        verdicts.add(n["verdict"])
        blowup = p["verdict"] == "diverged"  # its last steps amplify rounding (see BLOWUP)
        for key, a in p.items():
            b = n[key]
            if key in ("wall_time", "backend") or (blowup and key.startswith(("max_", "final_"))):
                continue
            if blowup and key == "reason":
                a, b = a.split(" ")[:2], b.split(" ")[:2]
            if isinstance(a, float) and isinstance(b, float):
                assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) or (math.isnan(a) and math.isnan(b)), key
            else:
                assert a == b, key
    assert {"converged", "diverged"} <= verdicts
    assert rows_n[-1]["sdp_max_level"] is not None, "V is streamed for the points with a certificate"
    assert tr_p.keys() == tr_n.keys()
    for key in tr_p:
        assert np.allclose(tr_p[key], tr_n[key], rtol=1e-9, atol=1e-12), key


@pytest.mark.parametrize("change", ["swap", "retype", "resize"])
def test_a_library_whose_layout_differs_in_one_field_is_refused_naming_it(change):
    lib = build.load()
    fields = layout.fields()
    i = next(j for j, f in enumerate(fields) if f[0] == "par.kpb")
    if change == "swap":  # two neighbours exchanged: the same size, other offsets
        (a, oa, sa, ka), (b, ob, sb, kb) = fields[i], fields[i + 1]
        fields[i], fields[i + 1] = (b, oa, sb, kb), (a, ob, sa, ka)
    elif change == "retype":  # int -> double where the sizes agree would pass a size check
        name, off, size, _ = fields[i]
        fields[i] = (name, off, size, 1)
    else:
        name, off, size, kind = fields[i]
        fields[i] = (name, off, size + 8, kind)
    with pytest.raises(build.NativeUnavailable, match=f"field {i}: .*par.kpb"):
        build.check_layout(lib, fields)
    build.check_layout(lib, layout.fields())  # the real declaration passes


@pytest.fixture
def no_compiler(monkeypatch, tmp_path):
    """A machine without a C compiler and without a cached build."""
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("TWOARM_MJ_CACHE", str(tmp_path / "cache"))
    for module, name, value in ((build, "_LIB", None), (build, "_ERROR", None), (simulation, "_NOTICED", False)):
        monkeypatch.setattr(module, name, value)


def test_auto_falls_back_to_python_with_one_notice_and_native_says_why(no_compiler, capsys):
    auto = load_config(None, ["sim.duration=0.01"])
    assert Simulation(auto).run().backend == "python"
    assert Simulation(auto).run().backend == "python"
    err = capsys.readouterr().err
    assert err.count("running the Python loop") == 1 and "no-such-cc" in err
    with pytest.raises(UserFacingError, match="no C compiler"):
        Simulation(load_config(None, ["sim.duration=0.01", "sim.backend=native"])).run()


def test_the_cli_reports_a_missing_compiler_for_backend_native_and_writes_nothing(no_compiler, tmp_path, root):
    out = tmp_path / "run"
    res = CliRunner().invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out),
                                       "--set", "sim.backend=native", "--set", "sim.duration=0.01"])
    assert res.exit_code == 1
    assert "no C compiler" in res.output and "Traceback" not in res.output
    assert not out.exists()


def test_an_unwritable_cache_is_reported_with_what_to_do(monkeypatch, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")  # a file where the cache folder should be
    monkeypatch.setenv("TWOARM_MJ_CACHE", str(blocker / "cache"))
    for module, name, value in ((build, "_LIB", None), (build, "_ERROR", None), (simulation, "_NOTICED", False)):
        monkeypatch.setattr(module, name, value)
    with pytest.raises(UserFacingError, match="TWOARM_MJ_CACHE"):
        build.load()
