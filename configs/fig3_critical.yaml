# Paper Fig. 3, critically damped gains: the force is regulated to zero fast, without
# overshoot, and the leader follows its command closely. omega_n = 30 rad/s, zeta = 1.
sim:
  duration: 3.0
leader:
  kp: [900, 900, 900]
  kd: [60, 60, 60]
follower:
  law: paper
  kp: [900, 900, 900]
  kd: [60, 60, 60]
