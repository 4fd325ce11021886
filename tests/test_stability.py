"""Section 5: the constants by hand, Eq. 18 reconstructed exactly, and theory against physics."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from conftest import run_config
from twoarm_mj.analysis.evaluate import evaluate
from twoarm_mj.model.loading import load_config
from twoarm_mj.model.disturbance import Kind, disturbance_series, kind_of
from twoarm_mj.analysis.error_system import ErrorSystem, reconstruct
from twoarm_mj.analysis.lyapunov import assess, gain_constants
from twoarm_mj.loop import simulate

HEAVY = ["scene.links=[{length: 1, mass: 20, inertia: 2}, {length: 1, mass: 20, inertia: 2}, "
         "{length: 0.5, mass: 10, inertia: 1}]", "scene.object.mass=5", "scene.object.inertia=0.4",
         "follower.law=decoupled"]


def _eig2(a, b, d):
    """Eigenvalues of the symmetric 2x2 [[a, b], [b, d]]."""
    mean, rad = (a + d) / 2, math.hypot((a - d) / 2, b)
    return mean - rad, mean + rad


def test_gain_constants_by_hand():
    k = gain_constants([2, 2, 2, 4, 4, 4], [9, 9, 9, 16, 16, 16])
    assert (k.lambda_c, k.lambda_mc, k.lambda_g, k.lambda_3) == (2, 4, 9, 4)
    assert k.Lambda_2 == pytest.approx(0.5 * 1 * 2 / 4)
    # P is block diagonal per axis: [[c^2 + 2g, c], [c, 2]]
    lo1, hi1 = _eig2(2 * 2 + 2 * 9, 2, 2)
    lo2, hi2 = _eig2(4 * 4 + 2 * 16, 4, 2)
    assert k.alpha_1 == pytest.approx(0.5 * min(lo1, lo2)) and k.alpha_2 == pytest.approx(0.5 * max(hi1, hi2))
    small = gain_constants([1.5] * 6, [0.5] * 6)  # lambda_g < 1 and lambda_mc < 2
    assert small.lambda_3 == 2 and small.Lambda_2 == pytest.approx(0.5 * 0.5 * 1.5 / 2)


def test_lambda_2_and_the_ultimate_bound_by_hand():
    C, G = np.full(6, 4.0), np.full(6, 16.0)
    X = np.zeros((3, 6))
    X[:, 0] = [2.0, 1.0, 0.5]
    Y = np.zeros((3, 6))
    Y[:, 3] = [1.0, 1.0, 0.5]
    Q0 = np.zeros((3, 6))
    Q0[:, 4] = [0.3, -0.2, 0.1]  # ||Q(t,0,0)||, max 0.3
    Q = Q0.copy()
    Q[:, 1] = [0.15, 0.2, 0.05]  # ||Q - Q0|| / (||X|| + ||Y||) = 0.05, 0.1, 0.05
    es = ErrorSystem(np.arange(3) * 0.1, X, Y, np.zeros((3, 6)), Q, Q0, C, G)
    s = assess(es, Kind.PERSISTENT, "bounded", 0.1)
    k = gain_constants(C, G)
    assert s.lambda_2 == pytest.approx(0.1) and s.Lambda_2 == pytest.approx(0.5)
    assert s.condition_holds and s.theorem == 2
    lam5 = 0.5 * min(4 * 16 - 2 * 0.1 * 4, 4 - 2 * 0.1 * 4)
    r = 4 * 0.3 / (math.sqrt(2) * lam5)
    assert s.ultimate_bound == pytest.approx(math.sqrt(k.alpha_2 / k.alpha_1) * r)
    assert s.q0_energy == pytest.approx((0.09 + 0.04 + 0.01) * 0.1)
    assert s.agrees  # ||z|| stays below that bound
    fails = assess(ErrorSystem(es.time, X, Y, es.Xdd, Q * 10, Q0, C, G), Kind.PERSISTENT, "bounded", 0.1)
    assert not fails.condition_holds and fails.ultimate_bound is None and fails.agrees is None


def test_disturbance_kinds_are_classified_by_the_theorems_assumptions():
    def kind(*terms):
        return kind_of(load_config(None, [f"disturbance.leader=[{', '.join(terms)}]"]).disturbance)

    assert kind() is Kind.NONE
    assert kind("{kind: decay, amplitude: 1, tau: 0.1}") is Kind.FINITE_ENERGY
    assert kind("{kind: pulse, amplitude: 1, width: 0.1}", "{kind: decay, amplitude: 2, tau: 1}") is Kind.FINITE_ENERGY
    for persistent in ("{kind: constant, amplitude: 1}", "{kind: sine, amplitude: 1, frequency: 2}",
                       "{kind: noise, amplitude: 1}"):
        assert kind(persistent) is Kind.PERSISTENT
        assert kind("{kind: pulse, amplitude: 1, width: 0.1}", persistent) is Kind.PERSISTENT


def test_disturbance_signals_have_their_shapes_and_the_seed_decides_the_noise():
    t = np.arange(4000) * 0.0005
    sets = ["disturbance.leader=[{kind: decay, amplitude: [2, 0, -1], start: 0.5, tau: 0.2}, "
            "{kind: pulse, amplitude: 1, start: 1.0, width: 0.1}]",
            "disturbance.follower=[{kind: noise, amplitude: [1, 2, 3], hold: 0.01}, "
            "{kind: sine, amplitude: 0.5, frequency: 2, start: 1.5}]"]
    cfg = load_config(None, sets).disturbance
    lead = disturbance_series(cfg, "leader", t)
    assert (lead[t < 0.5] == 0).all()
    np.testing.assert_allclose(lead[t == 0.5][0], [2, 0, -1])
    np.testing.assert_allclose(lead[np.isclose(t, 0.7)][0], np.array([2, 0, -1]) / math.e, rtol=1e-12)
    decay = np.where(t[:, None] >= 0.5, np.array([2, 0, -1]) * np.exp(-(t[:, None] - 0.5) / 0.2), 0.0)
    window = (t >= 1.0) & (t < 1.1)
    np.testing.assert_allclose(lead[window] - decay[window], 1.0, rtol=1e-12)
    np.testing.assert_allclose(lead[~window], decay[~window], rtol=1e-12, atol=1e-15)
    foll = disturbance_series(cfg, "follower", t)
    noise = foll[t < 1.5]
    assert (np.abs(noise) <= [1, 2, 3]).all() and np.abs(noise).max(axis=0).min() > 0.5
    held = noise[: 20 * (len(noise) // 20)].reshape(-1, 20, 3)  # 0.01 s = 20 steps
    assert (held == held[:, :1]).all(), "sample and hold"
    again = disturbance_series(load_config(None, sets).disturbance, "follower", t)
    other = disturbance_series(load_config(None, [*sets, "disturbance.seed=1"]).disturbance, "follower", t)
    assert np.array_equal(foll, again) and not np.array_equal(foll, other)


def test_the_error_system_is_exact_for_the_decoupled_law():
    """Decoupled, no disturbance: Q_F = F'' + K_df F' + K_pf F = 0, and Q_E = H_b*^-1 J_g^T F."""
    result = simulate(load_config(None, ["follower.law=decoupled", "sim.duration=0.5"]))
    es = reconstruct(result)
    assert np.abs(es.Q[:, 3:]).max() < 1e-8 * np.abs(es.G[3:] * es.X[:, 3:]).max()
    assert not es.Q0.any()
    e_dd = es.Xdd[:, :3]
    np.testing.assert_allclose(e_dd + es.C[:3] * es.Y[:, :3] + es.G[:3] * es.X[:, :3], es.Q[:, :3], atol=1e-9)
    assert np.abs(es.Q[:, :3]).max() > 1.0, "the force does push the leader"


def test_q_on_the_desired_motion_interpolates_its_matrices_faithfully():
    cfg = load_config(None, ["follower.law=paper", "sim.duration=1.2",
                             "disturbance.leader=[{kind: sine, amplitude: [5, 2, 1], frequency: 3}]",
                             "disturbance.follower=[{kind: noise, amplitude: 1, hold: 0.02}]"])
    result = simulate(cfg)
    coarse, exact = reconstruct(result), reconstruct(result, grid_step=cfg.sim.timestep)
    assert np.abs(coarse.Q0 - exact.Q0).max() < 1e-5 * np.abs(exact.Q0).max()


def test_V_never_increases_along_a_run_whose_condition_holds():
    ev = evaluate(simulate(load_config(None, [*HEAVY, "sim.duration=1.5"])))
    assert ev.stability.condition_holds and ev.stability.disturbance == "none"
    assert (np.diff(ev.V) <= 0).all()
    # the paper law on the same scene: the condition fails, and V does rise at times
    paper = evaluate(simulate(load_config(None, [*HEAVY, "follower.law=paper", "sim.duration=1.5"])))
    assert not paper.stability.condition_holds and (np.diff(paper.V) > 0).any()


def test_a_persistent_disturbance_run_stays_inside_the_predicted_bound(root):
    s = evaluate(run_config("disturbed_persistent")).stability
    assert s.disturbance == "persistent" and s.theorem == 2 and s.condition_holds
    assert s.observed != "diverged" and s.z_tail_max <= s.ultimate_bound and s.agrees


def test_theory_checked_against_physics_over_a_gain_sweep():
    """Every run the condition certifies does what its theorem predicts (a 30-run sweep)."""
    disturbances = {
        "none": [],
        "vanishing": ["disturbance.leader=[{kind: decay, amplitude: [20, 10, 5], start: 0.1, tau: 0.1}]"],
        "persistent": ["disturbance.leader=[{kind: sine, amplitude: [5, 2, 1], frequency: 2}]",
                       "disturbance.follower=[{kind: noise, amplitude: [1, 1, 0.5], hold: 0.02, start: 0.2}]"],
    }
    scenes = {"heavy": HEAVY, "paper": ["follower.law=paper"]}
    certified, outcomes = 0, []
    for (scene, (w, z)), (name, dist) in itertools.product(
            itertools.product(scenes, [(20, 1.0), (30, 0.5), (30, 1.0), (40, 2.0), (50, 1.0)]), disturbances.items()):
        gains = [f"{arm}.{g}={v}" for arm in ("leader", "follower") for g, v in (("kp", w * w), ("kd", 2 * z * w))]
        s = evaluate(simulate(load_config(None, [*scenes[scene], *gains, *dist, "sim.duration=1.2"]))).stability
        outcomes.append((scene, w, z, name, s.condition_holds, s.agrees))
        if s.condition_holds:
            certified += 1
            assert s.agrees, (scene, w, z, name, s.predicted, s.observed, s.z_tail_max)
    assert len(outcomes) == 30
    assert certified >= 10, "the sweep must exercise the theorems, not only the failing condition"
    assert any(scene == "paper" and not holds for scene, *_, holds, _ in outcomes)
