# Model error against gains: what the controllers believe the object weighs (the true object
# is 0.5 kg) against the follower's position gain, decoupled law, Fig. 3's other gains.
# The final force grows with the mass error and shrinks with K_pf (F = K_pf^-1 K_pp J_g
# H_b*^-1 dC at rest); results.parquet's final_force_norm shows it point by point.
base: ../configs/mismatch_object_mass.yaml
set: ["sim.duration=1.5"]
grid:
  controller_model.object.mass: {linspace: [0.3, 0.7, 9]}
  follower.kp: [400, 900, 1600, 2500]
chunk: 64
