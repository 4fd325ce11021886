# Model error: the controllers believe the object weighs 0.4 kg; it weighs 0.5 kg (a 20 %
# underestimate). With the decoupled law, which promises F'' + K_df F' + K_pf F = 0 for an
# exact model, the error shows cleanly: the leader under-compensates the object's weight,
# and at rest the force settles at F = K_pf^-1 K_pp J_g H_b*^-1 (C_b* - C_b*_est), about
# 0.2 N pushing the object up, instead of zero. The error scales with the mass error and flips
# sign when the mass is overestimated (README, "Robustness").
sim:
  duration: 3.0
leader:
  kp: [900, 900, 900]
  kd: [60, 60, 60]
follower:
  law: decoupled
  kp: [900, 900, 900]
  kd: [60, 60, 60]
controller_model:
  object: {mass: 0.4}
