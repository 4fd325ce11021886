"""The certificates: Q(t, X, Y) is the physics', the paper's test is sound and fails where the
arithmetic says it must, the SDP proves what it claims, and no certificate ever certifies a run
that diverges or leaves its bound (docs/stability.md)."""

from __future__ import annotations

import math
import warnings

import mujoco
import numpy as np
import pytest
import scipy.linalg

from conftest import ROOT
from twoarm_mj.analysis.certificates import certify, initial_error
from twoarm_mj.analysis.coupling import Coupling
from twoarm_mj.analysis.error_system import reconstruct
from twoarm_mj.analysis.plant import analysis_model
from twoarm_mj.analysis.evaluate import evaluate
from twoarm_mj.analysis.linearization import linearize
from twoarm_mj.analysis.sdp import SAFETY, balance_and_solve, invariant_levels, lyapunov_sdp
from twoarm_mj.loop import simulate
from twoarm_mj.model.kinematics import initial_state
from twoarm_mj.model.loading import load_config
from twoarm_mj.model.scene import SceneIndex
from twoarm_mj.sweep.engines import run_chunk
from twoarm_mj.sweep.points import expand_points, point_configs
from twoarm_mj.sweep.spec import load_sweep

HEAVY = ["scene.links=[{length: 1, mass: 20, inertia: 2}, {length: 1, mass: 20, inertia: 2}, "
         "{length: 0.5, mass: 10, inertia: 1}]", "scene.object.mass=5", "scene.object.inertia=0.4",
         "follower.law=decoupled"]
DISTURBED = ["disturbance.leader=[{kind: sine, amplitude: [5, 2, 1], frequency: 3}]",
             "disturbance.follower=[{kind: constant, amplitude: [1, 2, 0.5]}]"]


@pytest.mark.parametrize("sets", [[], DISTURBED, ["follower.law=decoupled"],
                                  ["controller_model.object.mass=0.4", "follower.law=decoupled"]],
                         ids=["paper", "disturbed", "decoupled", "controllers' model"])
def test_the_coupling_at_a_runs_states_is_what_the_run_did(sets):
    """Coupling builds a state from (t, X, Y) alone; along a run it gives the Q of Eq. 18 that
    the run's own accelerations give (reconstruct)."""
    cfg = load_config(None, [*sets, "sim.duration=1.0"])
    es = reconstruct(simulate(cfg), grid_step=cfg.sim.period)
    rows = np.arange(0, len(es.time), 97)
    coupling = Coupling(cfg)
    Q, valid = coupling(es.time[rows], es.X[rows], es.Y[rows])
    assert valid.all()
    assert np.abs(Q - es.Q[rows]).max() < 1e-11 * np.abs(es.Q).max()
    # and at zero error, the run's Q(t, 0, 0) (interpolated matrices) is the coupling's
    Q0, _ = coupling(es.time[rows], np.zeros((len(rows), 6)), np.zeros((len(rows), 6)))
    assert np.abs(Q0 - es.Q0[rows]).max() < 1e-9 * max(np.abs(es.Q0).max(), 1.0)


def _start_pose(cfg) -> tuple[np.ndarray, np.ndarray]:
    """H_b* and J_g at the leader's start pose, read from MuJoCo directly."""
    model = analysis_model(cfg)
    ix, data = SceneIndex.of(model), mujoco.MjData(model)
    data.qpos[ix.qpos_b] = initial_state(cfg)[0]
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jp, jr, ix.site_grasp)
    return M[ix.dof_b, ix.dof_b], np.vstack([jp[:2], jr[2:]])[:, ix.dof_b]


def test_the_decoupled_linearisation_is_the_force_pushing_the_leader():
    """Decoupled, no disturbance: Q_F = 0 at every state, Q_E = H_b*^-1 J_g^T F, so at t = 0
    dQ_E/dF = H_b*^-1 J_g^T (from MuJoCo at the start pose) and the F rows of A vanish."""
    cfg = load_config(None, ["follower.law=decoupled"])
    lin = linearize(Coupling(cfg, disturbed=False), np.array([0.0]))
    H_b, J_g = _start_pose(cfg)
    expected = np.linalg.solve(H_b, J_g.T)
    np.testing.assert_allclose(lin.A[0, :3, 3:6], expected, rtol=1e-5, atol=1e-7)
    assert np.abs(lin.A[0, 3:]).max() < 1e-4 * np.abs(expected).max() * cfg.follower.kp[0]


def test_no_choice_of_units_certifies_the_papers_own_example():
    """Fig. 3: the X-block of the coupling at the start pose, [[0, H_b*^-1 J_g^T], [K_pb K_pp J_g, 0]],
    has spectral radius sqrt(K_pb rho(K_pp J_g H_b*^-1 J_g^T)) ~ 624 1/s^2; lambda_2 >= 624 tau^2 in
    any time unit tau, and the ratio to Lambda_2 never drops below 1."""
    cfg = load_config(ROOT / "configs/fig3_critical.yaml")
    coupling = Coupling(cfg, disturbed=False)
    lin = linearize(coupling, np.array([0.0]))
    H_b, J_g = _start_pose(cfg)
    kpp = np.array(cfg.scene.gripper_stiffness)
    inner = (kpp[:, None] * J_g) @ np.linalg.solve(H_b, J_g.T)
    rho = math.sqrt(cfg.leader.kp[0] * np.abs(np.linalg.eigvals(inner)).max())
    assert 600 < rho < 650
    assert np.abs(np.linalg.eigvals(lin.A[0, :, :6])).max() == pytest.approx(rho, rel=1e-4)
    p = certify(cfg).paper
    assert p.kind == "lower bound" and p.lambda_2 >= rho and not p.holds
    assert p.no_units_bound >= 1.39  # the arithmetic at t = 0; the move only adds to it
    assert p.best_lambda_2 / p.best_threshold >= p.no_units_bound and not p.best_holds


def test_where_the_papers_test_holds_it_is_sound_and_V_falls_along_the_run():
    """The heavy scene, decoupled, a small initial force: lambda_2 is sampled over V <= V(z0);
    it is at least the ratio the run itself showed, the condition holds, V (Eq. 21) never rises
    along the run, and Theorem 1's prediction comes true."""
    cfg = load_config(None, [*HEAVY, "task.initial_force=[0.3, 0.2, 0.05]", "sim.duration=1.5"])
    ev = evaluate(simulate(cfg))
    paper = ev.stability["paper"]
    assert paper["kind"] == "sampled" and paper["samples"] > 500 and paper["holds"]
    assert paper["lambda_2"] >= ev.stability["along_run"]["lambda_2_along_run"]
    assert (np.diff(ev.V) <= 1e-12 * ev.V[0]).all()
    assert paper["agrees"] is True and ev.stability["observed"] == "converged"


def test_the_sdp_proves_what_it_solves_for():
    rng = np.random.default_rng(0)
    stable = [-np.eye(4) * 2 + rng.normal(0, 0.3, (4, 4)) for _ in range(5)]
    P, status = lyapunov_sdp(np.array(stable))
    assert status == "Solved" and np.linalg.eigvalsh(P).min() > 0
    for M in stable:
        assert np.linalg.eigvalsh(M.T @ P + P @ M).max() <= -1 + 1e-6
    unstable = np.array([np.diag([1.0, -1, -1, -1])])
    P, status = lyapunov_sdp(unstable)
    assert P is None and status != "Solved"
    # one matrix, sampled three times: the gaps cost nothing and the margin is the LMI's
    same = np.array([stable[0]] * 3)
    bal, _ = balance_and_solve(same, same[:2], same[:2])
    assert bal.eps == 0.0 and bal.margin == pytest.approx(1.0, abs=1e-5)
    # a midpoint off its chord: eps says by how much (SAFETY times, in balanced coordinates)
    bent = same[:1] + 0.1 * np.eye(4)
    bal, _ = balance_and_solve(same[:2], bent, same[:1])
    assert bal.eps == pytest.approx(SAFETY * np.linalg.norm(bal.S @ (0.1 * np.eye(4)) @ bal.Si, 2))


def test_the_invariant_levels_by_hand():
    # beta r - 2 lmax (L r^2 + q) < 0 between the roots; with L = 0 only the lower one
    lmin, lmax, beta, q = 0.5, 2.0, 1.0, 0.01
    roa, ult = invariant_levels(lmin, lmax, beta, 0.0, q, rho=3.0)
    assert ult == pytest.approx(lmax * (2 * lmax * q / beta) ** 2) and roa == pytest.approx(lmin * 9.0)
    L = 0.05
    r1, r2 = np.sort(np.roots([2 * lmax * L, -beta, 2 * lmax * q]))
    roa, ult = invariant_levels(lmin, lmax, beta, L, q, rho=100.0)
    assert ult == pytest.approx(lmax * r1**2) and roa == pytest.approx(lmin * r2**2)
    assert invariant_levels(lmin, lmax, beta, 1.0, 1.0, rho=100.0) == (None, None), "q too large"
    assert invariant_levels(lmin, lmax, -0.1, L, q, rho=100.0) == (None, None), "no decay"


def test_the_sdp_certifies_fig3_and_a_region_that_the_heavy_scene_stays_in():
    """Fig. 3's linearisation is proven stable (its 32 N start lies beyond any region found);
    the heavy scene started at 1 N is inside its region, stays in it and comes to rest."""
    fig3 = certify(load_config(ROOT / "configs/fig3_critical.yaml")).sdp
    assert fig3.certified and fig3.decay_rate > 0 and fig3.margin > 0.99
    cfg = load_config(None, [*HEAVY, "task.initial_force=[1, 0.5, 0.1]", "sim.duration=1.5"])
    ev = evaluate(simulate(cfg))
    sdp = ev.stability["sdp"]
    assert sdp["certified"] and sdp["holds_initial"] and sdp["agrees"] is True
    assert ev.V_sdp.max() <= sdp["level"] and ev.V_sdp[-1] < 1e-3 * ev.V_sdp[0], "V -> 0: nothing persists"
    z0 = initial_error(cfg)
    assert sdp["initial_level"] == pytest.approx(float(z0 @ certify(cfg).sdp.P @ z0))


def test_a_stateless_law_of_your_own_gets_the_built_in_laws_certificate():
    builtin = certify(load_config(None, ["follower.law=decoupled"])).sdp
    own = certify(load_config(None, ["follower.law=user_laws:MyDecoupled",
                                     "follower.params={kp: [900, 900, 900], kd: [60, 60, 60]}"])).sdp
    assert builtin.certified and own.certified
    assert own.decay_rate == pytest.approx(builtin.decay_rate, rel=1e-9)
    np.testing.assert_allclose(own.P, builtin.P, rtol=1e-9)


def _sample(path, k: int) -> list:
    spec = load_sweep(path)
    _, points = expand_points(spec)
    configs = point_configs(spec, path.parent, points)
    return [configs[i] for i in np.linspace(0, len(configs) - 1, k).round().astype(int)]


EXTRA = {"fig5 diverges": ["leader.kp=100", "follower.kp=100", "leader.kd=20", "follower.kd=20"],
         "heavy, 1 N": [*HEAVY, "task.initial_force=[1, 0.5, 0.1]", "sim.duration=1.5"]}
CHECKS = [*(p.stem for p in sorted((ROOT / "sweeps").glob("*.yaml"))), *EXTRA]


@pytest.mark.parametrize("case", CHECKS)
def test_no_certificate_certifies_a_run_that_diverges_or_leaves_its_bound(case):
    """The first and last point of every sweep in sweeps/, run to its full duration, a diverging
    Fig. 5 and a heavy scene inside its region: every certificate whose region holds the initial
    error is borne out (studies/certificates.py runs every point)."""
    path = ROOT / "sweeps" / f"{case}.yaml"
    configs = _sample(path, 2) if path.exists() else [load_config(None, EXTRA[case])]
    rows, _ = run_chunk([c.model_dump(mode="json") for c in configs])
    for row in rows:
        for name in ("paper", "sdp"):
            assert row[f"{name}_agrees"] is not False, (name, row)
        if row["verdict"] == "diverged":
            assert not row["sdp_holds_initial"] and not row["paper_holds"] and not row["paper_best_holds"]
    if case in EXTRA:  # the sample exercises both outcomes
        assert rows[0]["verdict"] == "diverged" if case == "fig5 diverges" else rows[0]["sdp_agrees"] is True


@pytest.mark.parametrize("sets", [[], ["task.move_time=0.15"], ["follower.law=decoupled", "task.move_time=0.15"],
                                  ["sim.duration=1.0", "task.move_time=1.0"]],
                         ids=["fig3", "fast move", "fast move, decoupled", "run ends with the move"])
def test_the_decay_rate_holds_between_the_samples_on_a_fine_grid(sets):
    """The certificate claims V' <= -2 alpha V along the linearisation at every t: check it at
    320 times (a fast move bends M(t) between samples; it must then not be certified)."""
    cfg = load_config(None, sets)
    sdp = certify(cfg).sdp
    if not sdp.certified:
        assert sets == ["task.move_time=0.15"], "the paper law's 0.15 s move bends too fast to certify"
        return
    T = cfg.task.move_time
    t = np.concatenate([np.linspace(0, np.nextafter(T, 0), 301), np.linspace(T, cfg.sim.duration, 20)])
    for M in linearize(Coupling(cfg, disturbed=False), t).M:
        rate = scipy.linalg.eigh(M.T @ sdp.P + sdp.P @ M, sdp.P, eigvals_only=True).max()
        assert rate <= -2 * sdp.decay_rate * (1 - 1e-6)


def test_the_disturbances_gain_is_bounded_from_their_peaks_not_their_samples():
    """A 10 Hz sine is zero at every 0.2 s sample: its state dependence must count all the same."""
    def L1(frequency):
        cfg = load_config(None, [*HEAVY, f"disturbance.leader=[{{kind: sine, amplitude: 3, frequency: {frequency}}}]"])
        return certify(cfg).sdp.L1

    assert L1(10.0) == pytest.approx(L1(9.7), rel=0.05) and L1(10.0) > 1.0


def test_no_initial_force_and_a_model_error_are_handled_as_the_theorems_say():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no 0/0 on the way
        p = certify(load_config(None, ["follower.law=decoupled", "task.initial_force=[0, 0, 0]"])).paper
    assert math.isfinite(p.lambda_2) and math.isfinite(p.best_lambda_2) and not p.persists
    # the controllers' wrong object mass leaves Q(t, 0, 0) at rest: Theorem 2, not 1
    cfg = load_config(ROOT / "configs/mismatch_object_mass.yaml")
    assert certify(cfg).paper.persists
    assert evaluate(simulate(cfg)).stability["paper"]["theorem"] == 2

