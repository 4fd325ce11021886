"""The built-in control laws (Eqs. 8-17), the terms they read, and the closed loops they promise."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twoarm_mj.laws import Step
from twoarm_mj.laws.computed_torque import ComputedTorque
from twoarm_mj.laws.direct_force import DirectForce
from twoarm_mj.loop import simulate
from twoarm_mj.loop.terms import Terms
from twoarm_mj.model.kinematics import initial_state, leader_ik
from twoarm_mj.model.loading import load_config
from twoarm_mj.model.scene import SceneIndex, build_model
from twoarm_mj.model.trajectory import cubic


def _random_step(rng) -> Step:
    def spd():
        A = rng.normal(size=(3, 3))
        return A @ A.T + 3 * np.eye(3)

    s = Step(lambda y: np.linalg.solve(s.H_b, y), lambda y: np.linalg.solve(s.H_a, y))
    s.H_a, s.H_b = spd(), spd()
    s.J_a, s.J_a_dot, s.J_g, s.J_g_dot = (rng.normal(size=(3, 3)) + 2 * np.eye(3) for _ in range(4))
    s.C_a, s.C_b, s.qd_a, s.qd_b, s.F, s.F_dot, s.E, s.E_dot, s.qdd_des = (rng.normal(size=3) for _ in range(9))
    s.kpp = rng.uniform(10, 200, 3)
    return s


@pytest.mark.parametrize("law", ["paper", "decoupled"])
def test_the_built_in_laws_are_eqs_8_and_16(law):
    rng = np.random.default_rng(3)
    for _ in range(20):
        s = _random_step(rng)
        kpb, kdb, kpf, kdf = (rng.uniform(1, 900, 3) for _ in range(4))
        u_b = s.qdd_des - kdb * s.E_dot - kpb * s.E
        s.tau_leader = ComputedTorque(kpb, kdb).torque(s)
        np.testing.assert_allclose(s.tau_leader, s.H_b @ u_b + s.C_b, rtol=1e-12)
        react = np.linalg.solve(s.H_b, s.J_g.T @ s.F)
        if law == "paper":  # cancels only J_a' q_a''s part from F': J_a' J_a^-1 K_pp^-1 F'
            a_ff, c = s.J_g @ react, s.J_a_dot @ np.linalg.solve(s.J_a, s.F_dot / s.kpp)
        else:  # cancels all of J_a' q_a'
            a_ff, c = s.J_g @ (u_b + react) + s.J_g_dot @ s.qd_b, s.J_a_dot @ s.qd_a
        x_acc = (-kdf * s.F_dot - kpf * s.F) / s.kpp + a_ff - c
        ref = s.H_a @ np.linalg.solve(s.J_a, x_acc) + s.J_a.T @ s.F + s.C_a
        np.testing.assert_allclose(DirectForce(kpf, kdf, law).torque(s), ref, rtol=1e-9, atol=1e-9)


def test_terms_match_mujoco_and_their_solves_the_mass_matrix():
    """Terms reads H, J, F from mjData; its mj_solveM solves equal H^-1 y of each arm's block."""
    cfg = load_config()
    model = build_model(cfg)
    data = mujoco.MjData(model)
    ix = SceneIndex.of(model)
    rng = np.random.default_rng(4)
    k = np.array(cfg.scene.gripper_stiffness)
    terms = Terms(model, data, ix, k, float(model.tendon_lengthspring[ix.tendon_phi][0]), 0.0)
    for _ in range(5):
        data.qpos[:] = rng.uniform(-3, 3, model.nq)
        data.qvel[:] = rng.uniform(-2, 2, model.nv)
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        terms.update()
        y = rng.normal(size=3)
        np.testing.assert_allclose(terms.solve_leader(y), np.linalg.solve(terms.H_b, y), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(terms.solve_follower(y), np.linalg.solve(terms.H_a, y), rtol=1e-10, atol=1e-12)
        # F' from the Jacobians equals the spring tendons' own velocities
        d_xy = data.site_xpos[ix.site_ee_a][:2] - data.site_xpos[ix.site_grasp][:2]
        np.testing.assert_allclose(terms.F[:2] @ d_xy / np.linalg.norm(d_xy) / k[0],
                                   data.ten_length[ix.tendon_xy], rtol=1e-12)
        np.testing.assert_allclose(terms.F_dot[2], k[2] * data.ten_velocity[ix.tendon_phi], rtol=1e-12)
        np.testing.assert_allclose(terms.F[:2] @ terms.F_dot[:2] / (k[0] ** 2 * data.ten_length[ix.tendon_xy]),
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
    """F'' + K_df F' + K_pf F = -K_pp (J_g u_b + J_g' q_b' - J_a' J_a^-1 J_g q_b') (Eq. 17,
    docs/control-laws.md)."""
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
        mujoco.mj_jacSite(model, data, jp, jr, ix.site_ee_a)
        J_a = np.vstack([jp[:2], jr[2:]])[:, ix.dof_a]
        mujoco.mj_jacDot(model, data, jp, jr, data.site_xpos[ix.site_ee_a], ix.body_ee_a)
        Jd_a = np.vstack([jp[:2], jr[2:]])[:, ix.dof_a]
        q_bd = trace["leader_qd"][k]
        u_b = qdd_des[k] - kdb * trace["error_dot"][k] - kpb * trace["error"][k]
        rhs = -kpp * (J_g @ u_b + Jd_g @ q_bd - Jd_a @ np.linalg.solve(J_a, J_g @ q_bd))
        lhs = Fdd[k] + kdf * Fd[k] + kpf * F[k]
        residual.append(np.abs(lhs - rhs).max())
        scale.append(np.abs(kpf * F[k]).max())
    # measured ~0.1 % of the largest K_pf F (the zero-order hold); the decoupled law's own
    # trace leaves ~15 %, so the bound tells the two laws apart
    assert max(residual) < 0.003 * max(scale), (max(residual), max(scale))


def test_the_closed_form_3x3_solve_and_determinant_match_lapack_and_refuse_singular_matrices():
    from twoarm_mj.laws.linalg import det3, solve3

    rng = np.random.default_rng(6)
    for _ in range(200):
        A, y = rng.normal(size=(3, 3)), rng.normal(size=3)
        np.testing.assert_allclose(solve3(A, y), np.linalg.solve(A, y), rtol=1e-8, atol=1e-10)
        assert math.isclose(det3(A), np.linalg.det(A), rel_tol=1e-9, abs_tol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        solve3(np.array([[1.0, 2, 3], [2, 4, 6], [0, 1, 1]]), np.ones(3))
