"""The testbed's model: the config schema and its loading, the scene (Eqs. 1-7, 13), planar
kinematics, the leader's reference motion and the disturbances."""
