# Torque limits: the Fig. 3 run asks up to 877 N m of the follower's first joint to cancel
# the initial force excitation. Here every joint torque is clipped, to (100, 50, 12) N m on
# the leader and (100, 60, 12) N m on the follower: the first 0.12 s saturate (the summary
# counts the steps, the trace `sat_leader`, `sat_follower`), regulation is slower, and it
# still converges.
sim:
  duration: 3.0
leader:
  kp: [900, 900, 900]
  kd: [60, 60, 60]
follower:
  law: paper
  kp: [900, 900, 900]
  kd: [60, 60, 60]
actuation:
  leader_torque_limit: [100, 50, 12]
  follower_torque_limit: [100, 60, 12]
