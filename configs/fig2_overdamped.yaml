# Paper Fig. 2, overdamped gains: the initial force decays slowly and the leader is late
# to follow its command. Both loops at omega_n = 30 rad/s with damping ratio 3
# (K_p = omega_n^2, K_d = 2 zeta omega_n), the paper's follower law, no disturbances.
sim:
  duration: 3.0
leader:
  kp: [900, 900, 900]
  kd: [180, 180, 180]
follower:
  law: paper
  kp: [900, 900, 900]
  kd: [180, 180, 180]
