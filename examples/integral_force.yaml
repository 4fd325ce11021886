# The paper's force law with integral action (examples/integral_force.py) against a constant
# disturbance torque on the follower's joints: the paper's law would hold the force off zero
# by K_pf^-1 K_pp J_a H_a^-1 D_a (1.5 N here: `bounded`); the integral brings it back to
# zero (`converged`, |F| within 0.5 N after 0.99 s).
sim:
  duration: 3.0
follower:
  law: examples.integral_force:IntegralForce
  params: {kp: 900, kd: 60, ki: 2000}
disturbance:
  follower:
    - {kind: constant, amplitude: [30, 15, 3]}
