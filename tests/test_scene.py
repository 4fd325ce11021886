"""The MJCF scene against an independent planar model of the paper's Table 1 (Eqs. 1, 7, 13)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twoarm_mj.model.config import Config
from twoarm_mj.model.loading import load_config
from twoarm_mj.model.kinematics import follower_end_pose, grasp_pose, leader_object_pose
from twoarm_mj.model.scene import MJCF_PATH, SceneIndex, build_model, build_spec

G = 9.81
LINKS = [(1.0, 2.0, 0.2), (1.0, 2.0, 0.2), (0.5, 1.0, 0.1)]  # Table 1: length, mass, inertia
OBJECT = (0.135, 0.5, 0.04)


def planar_arm(q, base_xy, yaw, bodies):
    """Mass matrix and gravity torques of a planar chain, from first principles.

    ``bodies``: (link index it rides on, distance of its centre along that link's axis from the
    link's joint, mass, inertia about its centre). Returns M (3, 3) and g (3,) such that the
    equation of motion reads M q'' + ... + g = tau (gravity -y).
    """
    angles = yaw + np.cumsum(q)
    joints = [np.asarray(base_xy, float)]
    for i in range(2):
        joints.append(joints[-1] + LINKS[i][0] * np.array([math.cos(angles[i]), math.sin(angles[i])]))
    M, g = np.zeros((3, 3)), np.zeros(3)
    for link, dist, mass, inertia in bodies:
        centre = joints[link] + dist * np.array([math.cos(angles[link]), math.sin(angles[link])])
        Jv = np.zeros((2, 3))
        for j in range(link + 1):
            r = centre - joints[j]
            Jv[:, j] = [-r[1], r[0]]  # z x r
        Jw = np.array([1.0 if j <= link else 0.0 for j in range(3)])
        M += mass * Jv.T @ Jv + inertia * np.outer(Jw, Jw)
        g += mass * G * Jv[1]
    return M, g


def arm_bodies(with_object: bool):
    bodies = [(i, LINKS[i][0] / 2, LINKS[i][1], LINKS[i][2]) for i in range(3)]
    if with_object:
        bodies.append((2, LINKS[2][0] + OBJECT[0] / 2, OBJECT[1], OBJECT[2]))
    return bodies


def planar_jacobian(q, base_xy, yaw, point):
    """Planar (x, y, phi) Jacobian of a point on link 3 (3, 3)."""
    angles = yaw + np.cumsum(q)
    joints = [np.asarray(base_xy, float)]
    for i in range(2):
        joints.append(joints[-1] + LINKS[i][0] * np.array([math.cos(angles[i]), math.sin(angles[i])]))
    J = np.ones((3, 3))
    for j in range(3):
        r = point - joints[j]
        J[0, j], J[1, j] = -r[1], r[0]
    return J


@pytest.fixture
def model():
    return mujoco.MjModel.from_xml_path(str(MJCF_PATH))


def test_mjcf_loads_alone_and_has_the_names_tools_rely_on(model):
    for i in (1, 2, 3):
        for arm in ("leader", "follower"):
            assert model.joint(f"{arm}_q{i}").type == mujoco.mjtJoint.mjJNT_HINGE
            assert model.actuator(f"{arm}_tau{i}").trntype == mujoco.mjtTrn.mjTRN_JOINT
    for site in ("leader_ee", "follower_ee", "grasp", "object"):
        model.site(site)
    assert model.nv == 6 and model.nu == 6
    assert not model.dof_damping.any()
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET


def test_checked_in_mjcf_equals_the_default_config_scene(model):
    spec_xml = build_spec(Config()).to_xml()
    assert spec_xml == mujoco.MjSpec.from_file(str(MJCF_PATH)).to_xml()
    built = build_model(Config())
    for field in ("body_mass", "body_inertia", "body_ipos", "body_pos", "body_quat", "site_pos",
                  "tendon_stiffness", "tendon_lengthspring", "geom_size"):
        np.testing.assert_array_equal(getattr(built, field), getattr(model, field), err_msg=field)
    np.testing.assert_array_equal(built.opt.gravity, model.opt.gravity)
    assert built.opt.timestep == model.opt.timestep and built.opt.integrator == model.opt.integrator


def test_config_changes_reach_the_model():
    cfg = load_config(None, [
        "scene.links.1.length=0.8", "scene.links.2.mass=1.5", "scene.object.mass=0.7",
        "scene.object.length=0.2", "scene.gripper_stiffness=[250,250,30]", "scene.gravity=[0,-1.62,0]",
        "scene.follower_base.x=3.0", "sim.timestep=0.001",
    ])
    m = build_model(cfg)
    assert m.body("leader_link2").mass[0] == 2.0 and m.body("follower_link3").mass[0] == 1.5
    assert m.body("leader_link3").pos[0] == 0.8 and m.body("follower_link2").ipos[0] == 0.4
    assert m.body("object").mass[0] == 0.7
    np.testing.assert_allclose(m.site("grasp").pos, [0.2, 0, 0])
    np.testing.assert_array_equal(m.tendon_stiffness, [250, 30])
    np.testing.assert_array_equal(m.opt.gravity, [0, -1.62, 0])
    assert m.body("follower_base").pos[0] == 3.0 and m.opt.timestep == 0.001


def test_mass_matrix_and_gravity_match_an_independent_planar_model(model):
    data = mujoco.MjData(model)
    ix = SceneIndex.of(model)
    rng = np.random.default_rng(0)
    M = np.zeros((model.nv, model.nv))
    for _ in range(20):
        data.qpos[:] = rng.uniform(-math.pi, math.pi, model.nq)
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, M)
        for dofs, qadr, base, yaw, obj in ((ix.dof_b, ix.qpos_b, (0, 0), 0.0, True),
                                           (ix.dof_a, ix.qpos_a, (3.2, 0), math.pi, False)):
            M_ref, g_ref = planar_arm(data.qpos[qadr], base, yaw, arm_bodies(obj))
            np.testing.assert_allclose(M[dofs, dofs], M_ref, atol=1e-12)
            np.testing.assert_allclose(data.qfrc_bias[dofs], g_ref, atol=1e-11)
        # the two arms are separate trees: no inertial coupling
        assert not M[ix.dof_a, ix.dof_b].any()


def test_gripper_spring_applies_exactly_minus_Ja_T_F_and_plus_Jg_T_F(model):
    cfg = Config()
    data = mujoco.MjData(model)
    ix = SceneIndex.of(model)
    kpp = np.array(cfg.scene.gripper_stiffness)
    rng = np.random.default_rng(1)
    for _ in range(20):
        data.qpos[:] = rng.uniform(-math.pi, math.pi, model.nq)
        mujoco.mj_forward(model, data)
        q_b, q_a = data.qpos[ix.qpos_b], data.qpos[ix.qpos_a]
        x_a, x_g = follower_end_pose(q_a, cfg), grasp_pose(q_b, cfg)
        F = kpp * (x_a - x_g)  # Eq. 13, with phi unwrapped
        J_a = planar_jacobian(q_a, (3.2, 0), math.pi, x_a[:2])
        J_g = planar_jacobian(q_b, (0, 0), 0.0, x_g[:2])
        np.testing.assert_allclose(data.qfrc_passive[ix.dof_a], -J_a.T @ F, atol=1e-9, rtol=0)
        np.testing.assert_allclose(data.qfrc_passive[ix.dof_b], J_g.T @ F, atol=1e-9, rtol=0)


def test_planar_kinematics_agree_with_mujoco_sites(model):
    cfg = Config()
    data = mujoco.MjData(model)
    ix = SceneIndex.of(model)
    rng = np.random.default_rng(2)
    for _ in range(10):
        data.qpos[:] = rng.uniform(-math.pi, math.pi, model.nq)
        mujoco.mj_kinematics(model, data)
        q_b, q_a = data.qpos[ix.qpos_b], data.qpos[ix.qpos_a]
        for pose, site in ((leader_object_pose(q_b, cfg), "object"), (grasp_pose(q_b, cfg), "grasp"),
                           (follower_end_pose(q_a, cfg), "follower_ee")):
            np.testing.assert_allclose(pose[:2], data.site(site).xpos[:2], atol=1e-12)
            xmat = data.site(site).xmat.reshape(3, 3)
            assert math.isclose(math.cos(pose[2]), xmat[0, 0], abs_tol=1e-12)
            assert math.isclose(math.sin(pose[2]), xmat[1, 0], abs_tol=1e-12)
