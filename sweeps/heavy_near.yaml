# The certificates' regions put to the test: the ten-times-heavier scene of
# configs/disturbed_persistent.yaml (decoupled law) started near its desired motion, with an
# initial force of [1, 0.5, 0.1] instead of Fig. 3's 32 N, under a persistent sinusoid on the
# leader's joints and sample-and-hold noise on the follower's, over both rate gains. Where the
# semidefinite certificate's invariant level set holds the initial error (sdp_holds_initial),
# V = z^T P z must stay inside it all run long (sdp_agrees); studies/certificates.py counts.
base: ../configs/disturbed_persistent.yaml
set: ["sim.duration=1.5", "task.initial_force=[1, 0.5, 0.1]",
      "disturbance.leader=[{kind: sine, amplitude: 1, frequency: 2}]",
      "disturbance.follower=[{kind: noise, amplitude: [0.2, 0.2, 0.1], hold: 0.02}]"]
grid:
  leader.kd: {linspace: [5, 120, 16]}
  follower.kd: {linspace: [5, 120, 16]}
chunk: 64
