"""The plant as the analysis sees it: the scene with acceleration sensors, and what they read.

F'' = K_pp (x_a'' - x_g'') needs the end point's and the grasp point's accelerations, which
MuJoCo's ``framelinacc`` / ``frameangacc`` sensors on ``follower_ee`` and ``grasp`` give after
a forward pass. They are added to an analysis copy of the scene only, so the simulated plant
never pays for them.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twoarm_mj.model.config import Config
from twoarm_mj.model.scene import build_spec

__all__ = ["analysis_model", "sensor_addresses", "relative_acceleration", "coupling_of"]

SENSORS = (("acc_a", "framelinacc", "follower_ee"), ("acc_g", "framelinacc", "grasp"),
           ("alpha_a", "frameangacc", "follower_ee"), ("alpha_g", "frameangacc", "grasp"))


def analysis_model(cfg: Config) -> mujoco.MjModel:
    """The plant of ``cfg`` with the four acceleration sensors."""
    spec = build_spec(cfg)
    for name, kind, site in SENSORS:
        sensor = spec.add_sensor(name=name, type=getattr(mujoco.mjtSensor, f"mjSENS_{kind.upper()}"))
        sensor.objtype = mujoco.mjtObj.mjOBJ_SITE
        sensor.objname = site
    return spec.compile()


def sensor_addresses(model: mujoco.MjModel) -> dict[str, int]:
    return {name: int(model.sensor(name).adr[0]) for name, _, _ in SENSORS}


def relative_acceleration(sensordata: np.ndarray, adr: dict[str, int]) -> np.ndarray:
    """x_a'' - x_g'' (..., 3) [m/s^2, m/s^2, rad/s^2] from sensordata rows (..., nsensordata).
    Both linear accelerations carry the same gravity offset, which cancels in the difference."""
    s = np.asarray(sensordata)
    rel = np.empty(s.shape[:-1] + (3,))
    rel[..., :2] = s[..., adr["acc_a"]:adr["acc_a"] + 2] - s[..., adr["acc_g"]:adr["acc_g"] + 2]
    rel[..., 2] = s[..., adr["alpha_a"] + 2] - s[..., adr["alpha_g"] + 2]
    return rel


def coupling_of(qacc_b: np.ndarray, qdd_d: np.ndarray, rel: np.ndarray, kpp: np.ndarray, X: np.ndarray,
                Y: np.ndarray, C: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X'', Q) of Eq. 18 from what MuJoCo gave: E'' = q_b'' - q_d'', F'' = K_pp (x_a'' - x_g''),
    Q = X'' + C X' + G X (any leading shape)."""
    Xdd = np.concatenate([qacc_b - qdd_d, kpp * rel], axis=-1)
    return Xdd, Xdd + C * Y + G * X
