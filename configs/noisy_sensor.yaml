# A real force sensor: a constant bias of (0.8, -0.6, 0) and white noise of standard deviation
# (0.5 N, 0.5 N, 0.05 N m) per control step, smoothed by a first-order filter of 5 ms. The
# controllers regulate what they measure, so the true force settles about 1 N off zero, near
# -bias (outside the 0.5 N band: the verdict is `bounded`), and the noise reaches the torques.
# The Fig. 3 gains and the paper's law.
sim:
  duration: 3.0
leader:
  kp: [900, 900, 900]
  kd: [60, 60, 60]
follower:
  law: paper
  kp: [900, 900, 900]
  kd: [60, 60, 60]
sensing:
  seed: 3
  force_noise: [0.5, 0.5, 0.05]
  force_bias: [0.8, -0.6, 0.0]
  filter_tau: 0.005
