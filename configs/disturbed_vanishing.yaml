# Theorem 1 (finite-energy disturbances): a decaying step on the leader's joints and a short
# pulse on the follower's, in a scene with arms and object ten times heavier (industrial
# scale) and the decoupled law. The run converges. The paper's test, made sound, cannot say
# so: the region its argument needs (V <= V(z0), with F0 = 32 N) reaches states where the
# follower's law blows up. The semidefinite certificate proves the linearisation locally
# stable; `twoarm-mj analyze` prints both (README, stability analysis).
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
