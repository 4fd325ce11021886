"""Section 5: the constants by hand, the disturbances, and Eq. 18 reconstructed from a run exactly.

The certificates built on them are tested in test_certificates.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twoarm_mj.model.loading import load_config
from twoarm_mj.model.disturbance import Kind, disturbance_series, kind_of
from twoarm_mj.analysis.error_system import reconstruct
from twoarm_mj.analysis.lyapunov import gain_constants
from twoarm_mj.loop import simulate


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
    assert np.abs(es.Q0).max() < 1e-9, "Q(t, 0, 0) = 0: nothing drives the decoupled loops"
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
