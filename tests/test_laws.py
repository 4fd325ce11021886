"""The control laws (Eqs. 8-17): batch axis, and the closed loops they promise in MuJoCo."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twoarm_mj.config import Law, load_config
from twoarm_mj.follower import feedforward, follower_torque
from twoarm_mj.leader import leader_acceleration, leader_torque, reaction_acceleration
from twoarm_mj.scene import SceneIndex, build_model
from twoarm_mj.runner import simulate
from twoarm_mj.trajectory import cubic
from twoarm_mj.dynamics import Terms
from twoarm_mj.kinematics import initial_state, leader_ik


def _spd(rng, n):
    A = rng.normal(size=(n, 3, 3))
    return A @ A.transpose(0, 2, 1) + 3 * np.eye(3)


@pytest.mark.parametrize("law", list(Law))
def test_laws_accept_a_leading_batch_axis(law):
    rng = np.random.default_rng(3)
    n = 7
    H_a, H_b = _spd(rng, n), _spd(rng, n)
    J_a, Jd_a, J_g, Jd_g = (rng.normal(size=(n, 3, 3)) + 2 * np.eye(3) for _ in range(4))
    C_a, C_b, qd_a, qd_b, F, Fd, e, ed, qdd = (rng.normal(size=(n, 3)) for _ in range(9))
    kp, kd, kpp = rng.uniform(1, 900, (n, 3)), rng.uniform(1, 60, (n, 3)), rng.uniform(10, 200, (n, 3))
    u = leader_acceleration(e, ed, qdd, kp, kd)
    tau_b = leader_torque(H_b, C_b, u)
    a_ff = feedforward(law, reaction_acceleration(H_b, J_g, F), J_g, Jd_g, u, qd_b)
    tau_a = follower_torque(H_a, C_a, J_a, Jd_a, qd_a, F, Fd, a_ff, kpp, kp, kd)
    for i in range(n):
        u_i = leader_acceleration(e[i], ed[i], qdd[i], kp[i], kd[i])
        np.testing.assert_allclose(tau_b[i], H_b[i] @ u_i + C_b[i], rtol=1e-12)
        react = np.linalg.solve(H_b[i], J_g[i].T @ F[i])
        aff_i = J_g[i] @ react if law is Law.PAPER else J_g[i] @ (u_i + react) + Jd_g[i] @ qd_b[i]
        x_acc = (-kd[i] * Fd[i] - kp[i] * F[i]) / kpp[i] + aff_i - Jd_a[i] @ qd_a[i]
        ref = H_a[i] @ np.linalg.solve(J_a[i], x_acc) + J_a[i].T @ F[i] + C_a[i]
        np.testing.assert_allclose(tau_a[i], ref, rtol=1e-10, atol=1e-9)


def test_terms_match_mujoco_and_the_batch_reaction():
    """Terms reads H, J, F from mjData; its mj_solveM reaction equals the batch formula."""
    cfg = load_config()
    model = build_model(cfg)
    data = mujoco.MjData(model)
    ix = SceneIndex.of(model)
    rng = np.random.default_rng(4)
    terms = Terms(model, data, ix, cfg)
    for _ in range(5):
        data.qpos[:] = rng.uniform(-3, 3, model.nq)
        data.qvel[:] = rng.uniform(-2, 2, model.nv)
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        terms.update()
        np.testing.assert_allclose(terms.reaction(terms.F), reaction_acceleration(terms.H_b, terms.J_g, terms.F),
                                   rtol=1e-10, atol=1e-12)
        # F' from the Jacobians equals the spring tendons' own velocities
        k = np.array(cfg.scene.gripper_stiffness)
        d_xy = data.site_xpos[ix.site_ee_a][:2] - data.site_xpos[ix.site_grasp][:2]
        np.testing.assert_allclose(terms.F[:2] @ d_xy / np.linalg.norm(d_xy) / k[0],
                                   data.ten_length[ix.tendon_xy], rtol=1e-12)
        np.testing.assert_allclose(terms.Fd[2], k[2] * data.ten_velocity[ix.tendon_phi], rtol=1e-12)
        np.testing.assert_allclose(terms.F[:2] @ terms.Fd[:2] / (k[0] ** 2 * data.ten_length[ix.tendon_xy]),
                                   data.ten_velocity[ix.tendon_xy], rtol=1e-10)


def second_order_response(f0, c, k, t):
    """Closed-form solution of f'' + c f' + k f = 0, f(0) = f0, f'(0) = 0 (per axis)."""
    disc = c * c - 4 * k
    if abs(disc) < 1e-12:
        w = c / 2
        return f0 * (1 + w * t) * np.exp(-w * t)
    if disc < 0:
        s, wd = -c / 2, math.sqrt(-disc) / 2
        return f0 * np.exp(s * t) * (np.cos(wd * t) - s / wd * np.sin(wd * t))
    r1, r2 = (-c + math.sqrt(disc)) / 2, (-c - math.sqrt(disc)) / 2
    return f0 * (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)


def _decoupled_error(kp, kd, timestep):
    cfg = load_config(None, ["follower.law=decoupled", f"follower.kp={kp}", f"follower.kd={kd}",
                             "sim.duration=1.5", f"sim.timestep={timestep}"])
    trace = simulate(cfg).trace
    f0 = np.array(cfg.task.initial_force)
    expected = np.stack([second_order_response(f, kd, kp, trace["time"]) for f in f0], axis=1)
    return np.abs(trace["force"] - expected).max() / np.abs(f0).max()


@pytest.mark.parametrize("gains", [(900, 60), (400, 100)], ids=["critical", "over"])
def test_decoupled_force_follows_the_closed_form_within_half_a_percent(gains):
    """F'' + K_df F' + K_pf F = 0 at the default timestep, error <= 0.5 % of max |F0|."""
    err = _decoupled_error(*gains, timestep=load_config().sim.timestep)
    assert err <= 0.005, f"max error {err:.3%} of max |F0|"


def test_decoupled_error_is_the_first_order_zero_order_hold():
    """Lightly damped gains (zeta = 0.2) need a finer step for 0.5 %: the error halves with dt."""
    coarse, fine = _decoupled_error(900, 12, 0.0005), _decoupled_error(900, 12, 0.00025)
    assert fine <= 0.005 < coarse
    assert 1.8 < coarse / fine < 2.2


def test_paper_law_closes_the_loop_of_eq17_along_the_trace():
    """F'' + K_df F' + K_pf F = -K_pp (J_g u_b + J_g' q_b') (notes/control-laws.md)."""
    cfg = load_config(None, ["follower.law=paper", "sim.duration=1.2"])
    trace = simulate(cfg).trace
    model = build_model(cfg)
    data = mujoco.MjData(model)
    ix = SceneIndex.of(model)
    dt = cfg.sim.timestep
    q_b0, _ = initial_state(cfg)
    _, _, qdd_des = cubic(q_b0, leader_ik(cfg.task.object_goal, cfg), cfg.task.move_time, trace["time"])
    kpp, kpb, kdb = (np.array(v) for v in (cfg.scene.gripper_stiffness, cfg.leader.kp, cfg.leader.kd))
    kpf, kdf = np.array(cfg.follower.kp), np.array(cfg.follower.kd)
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    F, Fd = trace["force"], trace["force_dot"]
    Fdd = (Fd[1:] - Fd[:-1]) / dt  # mean F'' over each step, whose torque was held
    residual, scale = [], []
    for k in range(0, len(trace) - 1, 7):
        data.qpos[ix.qpos_b], data.qvel[ix.dof_b] = trace["leader_q"][k], trace["leader_qd"][k]
        data.qpos[ix.qpos_a], data.qvel[ix.dof_a] = trace["follower_q"][k], trace["follower_qd"][k]
        mujoco.mj_forward(model, data)
        mujoco.mj_jacSite(model, data, jp, jr, ix.site_grasp)
        J_g = np.vstack([jp[:2], jr[2:]])[:, ix.dof_b]
        mujoco.mj_jacDot(model, data, jp, jr, data.site_xpos[ix.site_grasp], ix.body_grasp)
        Jd_g = np.vstack([jp[:2], jr[2:]])[:, ix.dof_b]
        u_b = qdd_des[k] - kdb * trace["error_dot"][k] - kpb * trace["error"][k]
        rhs = -kpp * (J_g @ u_b + Jd_g @ trace["leader_qd"][k])
        lhs = Fdd[k] + kdf * Fd[k] + kpf * F[k]
        residual.append(np.abs(lhs - rhs).max())
        scale.append(np.abs(kpf * F[k]).max())
    # measured ~0.1 % of the largest K_pf F (the zero-order hold); the decoupled law's own
    # trace leaves ~15 %, so the bound tells the two laws apart
    assert max(residual) < 0.003 * max(scale), (max(residual), max(scale))


def test_the_closed_form_3x3_solve_and_determinant_match_lapack_and_refuse_singular_matrices():
    from twoarm_mj.follower import det3, solve3

    rng = np.random.default_rng(6)
    for _ in range(200):
        A, y = rng.normal(size=(3, 3)), rng.normal(size=3)
        np.testing.assert_allclose(solve3(A, y), np.linalg.solve(A, y), rtol=1e-8, atol=1e-10)
        assert math.isclose(det3(A), np.linalg.det(A), rel_tol=1e-9, abs_tol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        solve3(np.array([[1.0, 2, 3], [2, 4, 6], [0, 1, 1]]), np.ones(3))
