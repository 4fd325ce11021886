# Theorem 1 (finite-energy disturbances): a decaying step on the leader's joints and a short
# pulse on the follower's. The condition lambda_2 < Lambda_2 holds here, so the theorem
# predicts X, Y -> 0, and the run converges.
#
# Why not the paper's own scene: Lambda_2 can never exceed 1/2, while the coupling
# H_b*^-1 J_g^T F alone makes lambda_2 about 1 with Table 1's masses (and the paper law's
# K_pp J_g (K_db E' + K_pb E) makes it 40 or more). Arms and object ten times heavier
# (industrial scale), with the decoupled law, bring lambda_2 down to about 0.1 + what the
# disturbances add: a scene where the sufficient condition can certify anything at all.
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
  leader:
    - {kind: decay, amplitude: [20, 10, 5], start: 0.5, tau: 0.3}
  follower:
    - {kind: pulse, amplitude: [2, 1, 0.5], start: 1.5, width: 0.2}
