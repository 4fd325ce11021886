# Where the stability condition certifies anything: the ten-times-heavier scene of
# configs/disturbed_vanishing.yaml with the decoupled law, over the leader's and the
# follower's rate gains (position gains 900 1/s^2). Here lambda_2 is about 0.1 and
# Lambda_2 = 1/2 lambda_c / lambda_3 = 1/2 min(K_db, K_df) / max(2, K_db, K_df), so the
# condition certifies the points whose two damping gains are within a factor of about 5 of
# each other; map.png outlines them. (Certified points with very low damping still converge,
# only more slowly than 1.5 s allows: Theorem 1 is asymptotic.)
base: ../configs/disturbed_vanishing.yaml
set: ["sim.duration=1.5", "disturbance.leader=[]", "disturbance.follower=[]"]
grid:
  leader.kd: {linspace: [5, 120, 16]}
  follower.kd: {linspace: [5, 120, 16]}
chunk: 256
