# The paper's scenario (Fig. 3's leader) with an impedance-type follower of your own: the
# follower's end point held to the grasp point by a task-space spring and damper
# (examples/impedance_follower.py) instead of the paper's force law.
sim:
  duration: 3.0
follower:
  law: examples.impedance_follower:ImpedanceFollower
  params:
    stiffness: [1000, 1000, 100]
    damping: [150, 150, 15]
