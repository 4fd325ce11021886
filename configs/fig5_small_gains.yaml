# Paper Fig. 5, inappropriately small gains: unstable. With the paper's law the leader's
# feedback reaches the force loop amplified by K_pp; below K_pf ~ max eig(K_pp J_g H_b*^-1
# J_g^T) (about 430 1/s^2 here, docs/control-laws.md) that loop is positive feedback.
# omega_n = 10 rad/s, zeta = 1: K_pf = 100 is well below it; the divergence detector stops
# the run when a follower joint, driven towards a singular configuration, passes
# sim.max_joint_velocity.
sim:
  duration: 3.0
leader:
  kp: [100, 100, 100]
  kd: [20, 20, 20]
follower:
  law: paper
  kp: [100, 100, 100]
  kd: [20, 20, 20]
