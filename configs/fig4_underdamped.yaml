# Paper Fig. 4, underdamped gains: fast, with an oscillating transient in the force that
# shakes the leader, but both settle. omega_n = 30 rad/s, zeta = 0.2.
sim:
  duration: 3.0
leader:
  kp: [900, 900, 900]
  kd: [12, 12, 12]
follower:
  law: paper
  kp: [900, 900, 900]
  kd: [12, 12, 12]
