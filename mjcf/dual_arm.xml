<!--
  twoarm-mj default scene: the paper's dual three-link planar arms (Table 1).

  Plane and placement: the arms move in the vertical x-y plane, gravity along -y, hinge axes
  along z. The leader (arm b) stands at the origin facing +x; the follower (arm a) stands
  3.2 m away at (3.2, 0) facing -x (yaw 180 deg). The paper does not give the base placement;
  twoarm_mj.scene documents the choice and configs can move both bases.

  Links: point masses at each link's middle plus an inertia about the link centre (z axis);
  the x and y inertias only have to be valid, they never act in planar motion.

  Object (Table 1 row Le): a rigid child of the leader's last link, no joint, so MuJoCo folds
  its mass into the leader and the leader block of qM is the paper's H_b* (Eq. 7).

  Gripper / force sensor (Eq. 13), F = K_pp (x_a - x_g), made of two exact linear springs:
  - gripper_xy: a spatial tendon of zero rest length between follower_ee and grasp; with
    stiffness k it applies exactly k (p_grasp - p_follower_ee) at the follower's end point
    and the opposite force at the grasp point (k_x = k_y = k: the spring is isotropic).
  - gripper_phi: a fixed tendon sum(q_follower) - sum(q_leader), the relative angle of the
    follower's end frame and the object, with stiffness k_phi.
  Not an equality constraint: soft constraints respond mass-normalised, not in N/m.

  This file equals the scene built from the default config (tests/test_scene.py checks it).
-->
<mujoco model="twoarm_mj">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0005" integrator="RK4" gravity="0 -9.81 0">
    <flag contact="disable" autoreset="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 0 1" damping="0" armature="0"/>
    <geom type="capsule" size="0.03" contype="0" conaffinity="0" density="0" rgba="0.55 0.6 0.7 1"/>
    <site size="0.02" rgba="0.9 0.2 0.2 1"/>
    <motor ctrllimited="false"/>
  </default>

  <worldbody>
    <light pos="1.6 1 4" dir="0 0 -1"/>
    <!-- Leader, arm b -->
    <body name="leader_base" pos="0 0 0">
      <geom name="leader_base" type="cylinder" size="0.08 0.05" rgba="0.2 0.2 0.2 1"/>
      <body name="leader_link1" pos="0 0 0">
        <joint name="leader_q1"/>
        <inertial pos="0.5 0 0" mass="2" diaginertia="0.2 0.2 0.2"/>
        <geom name="leader_link1" fromto="0 0 0 1 0 0" rgba="0.25 0.45 0.85 1"/>
        <body name="leader_link2" pos="1 0 0">
          <joint name="leader_q2"/>
          <inertial pos="0.5 0 0" mass="2" diaginertia="0.2 0.2 0.2"/>
          <geom name="leader_link2" fromto="0 0 0 1 0 0" rgba="0.25 0.45 0.85 1"/>
          <body name="leader_link3" pos="1 0 0">
            <joint name="leader_q3"/>
            <inertial pos="0.25 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
            <geom name="leader_link3" fromto="0 0 0 0.5 0 0" rgba="0.25 0.45 0.85 1"/>
            <site name="leader_ee" pos="0.5 0 0"/>
            <body name="object" pos="0.5 0 0">
              <inertial pos="0.0675 0 0" mass="0.5" diaginertia="0.04 0.04 0.04"/>
              <geom name="object" type="box" pos="0.0675 0 0" size="0.0675 0.04 0.04" rgba="0.95 0.65 0.15 1"/>
              <site name="object" pos="0.0675 0 0"/>
              <site name="grasp" pos="0.135 0 0" rgba="0.1 0.8 0.2 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
    <!-- Follower, arm a -->
    <body name="follower_base" pos="3.2 0 0" euler="0 0 3.141592653589793">
      <geom name="follower_base" type="cylinder" size="0.08 0.05" rgba="0.2 0.2 0.2 1"/>
      <body name="follower_link1" pos="0 0 0">
        <joint name="follower_q1"/>
        <inertial pos="0.5 0 0" mass="2" diaginertia="0.2 0.2 0.2"/>
        <geom name="follower_link1" fromto="0 0 0 1 0 0" rgba="0.85 0.35 0.3 1"/>
        <body name="follower_link2" pos="1 0 0">
          <joint name="follower_q2"/>
          <inertial pos="0.5 0 0" mass="2" diaginertia="0.2 0.2 0.2"/>
          <geom name="follower_link2" fromto="0 0 0 1 0 0" rgba="0.85 0.35 0.3 1"/>
          <body name="follower_link3" pos="1 0 0">
            <joint name="follower_q3"/>
            <inertial pos="0.25 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
            <geom name="follower_link3" fromto="0 0 0 0.5 0 0" rgba="0.85 0.35 0.3 1"/>
            <!-- end frame turned 180 deg: its x axis points back along the link, the way the
                 object points when the gripper holds it, so phi_a = phi_g in the rest grasp -->
            <site name="follower_ee" pos="0.5 0 0" euler="0 0 3.141592653589793"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <spatial name="gripper_xy" stiffness="100" springlength="0" width="0.005" rgba="0.1 0.8 0.2 1">
      <site site="follower_ee"/>
      <site site="grasp"/>
    </spatial>
    <fixed name="gripper_phi" stiffness="100" springlength="0">
      <joint joint="follower_q1" coef="1"/>
      <joint joint="follower_q2" coef="1"/>
      <joint joint="follower_q3" coef="1"/>
      <joint joint="leader_q1" coef="-1"/>
      <joint joint="leader_q2" coef="-1"/>
      <joint joint="leader_q3" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="leader_tau1" joint="leader_q1"/>
    <motor name="leader_tau2" joint="leader_q2"/>
    <motor name="leader_tau3" joint="leader_q3"/>
    <motor name="follower_tau1" joint="follower_q1"/>
    <motor name="follower_tau2" joint="follower_q2"/>
    <motor name="follower_tau3" joint="follower_q3"/>
  </actuator>
</mujoco>
