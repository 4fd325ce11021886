# Theorem 2 (persistent, bounded disturbances): a sinusoid on the leader's joints and
# seeded sample-and-hold noise on the follower's, for the whole run, in the ten-times-heavier
# scene of disturbed_vanishing.yaml with the decoupled law. The run stays close to its
# desired motion. `twoarm-mj analyze` checks both certificates against it (README, stability
# analysis); sweeps/heavy_near.yaml starts this scene near its desired motion, where the
# semidefinite certificate's region holds the initial error.
sim:
  duration: 3.0
leader:
  kp: [900, 900, 900]
  kd: [60, 60, 60]
follower:
  law: decoupled
  kp: [900, 900, 900]
  kd: [60, 60, 60]
scene:
  links:
    - {length: 1.0, mass: 20.0, inertia: 2.0}
    - {length: 1.0, mass: 20.0, inertia: 2.0}
    - {length: 0.5, mass: 10.0, inertia: 1.0}
  object: {length: 0.135, mass: 5.0, inertia: 0.4}
disturbance:
  seed: 7
  leader:
    - {kind: sine, amplitude: [5, 2, 1], frequency: 1.0}
  follower:
    - {kind: noise, amplitude: [1, 1, 0.5], hold: 0.02}
