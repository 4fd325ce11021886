# A 1024-point gain sweep of the paper's scenario (Fig. 3 base, paper law): 32 follower
# position gains by 32 follower rate gains, the leader kept at omega_n = 30 rad/s, zeta = 1.
base: ../configs/fig3_critical.yaml
set: ["sim.duration=2.0"]
grid:
  follower.kp: {linspace: [100, 2500, 32]}
  follower.kd: {linspace: [5, 160, 32]}
chunk: 256
