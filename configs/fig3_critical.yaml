# Paper Fig. 3, critically damped gains: the force is regulated to zero fast (F_x dips
# past zero to -0.17 N at 0.3 s, under 1 % of its 20 N start: the leader's motion, which the
# paper's law does not anticipate, drives the force loop) and the leader follows its command
# closely. omega_n = 30 rad/s, zeta = 1.
sim:
  duration: 3.0
leader:
  kp: [900, 900, 900]
  kd: [60, 60, 60]
follower:
  law: paper
  kp: [900, 900, 900]
  kd: [60, 60, 60]
