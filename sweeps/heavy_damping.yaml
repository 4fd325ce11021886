# The ten-times-heavier scene of configs/disturbed_vanishing.yaml with the decoupled law,
# over the leader's and the follower's rate gains (position gains 900 1/s^2), undisturbed.
# Every point's linearisation is checked by the semidefinite certificate and the paper's test
# (map.png outlines what each certifies); studies/certificates.py counts them against the
# physics.
base: ../configs/disturbed_vanishing.yaml
set: ["sim.duration=1.5", "disturbance.leader=[]", "disturbance.follower=[]"]
grid:
  leader.kd: {linspace: [5, 120, 16]}
  follower.kd: {linspace: [5, 120, 16]}
chunk: 256
