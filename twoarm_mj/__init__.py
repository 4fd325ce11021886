"""twoarm-mj: the two-arm leader/follower force-position testbed in MuJoCo.

Example::

    from twoarm_mj import load_config, simulate, summarize
    result = simulate(load_config("configs/fig3_critical.yaml"))
    summarize(result).verdict   # 'converged'

The package's layers: :mod:`~twoarm_mj.model` (config, scene, kinematics, reference,
disturbances), :mod:`~twoarm_mj.laws` (the control laws and their protocol),
:mod:`~twoarm_mj.loop` (the reference loop and the compiled one), :mod:`~twoarm_mj.analysis`
(metrics and the stability test), :mod:`~twoarm_mj.io` (run folders, recording, figures),
:mod:`~twoarm_mj.sweep` and :mod:`~twoarm_mj.cli`.
"""

from twoarm_mj.analysis.metrics import Summary, Verdict, summarize
from twoarm_mj.errors import ConfigError, TwoArmError
from twoarm_mj.laws import Law, RunInfo, Step
from twoarm_mj.loop import COLUMNS, Divergence, RunResult, Simulation, Trace, simulate
from twoarm_mj.model.config import Config
from twoarm_mj.model.loading import load_config

__all__ = [
    "COLUMNS", "Config", "ConfigError", "Divergence", "Law", "RunInfo", "RunResult", "Simulation", "Step",
    "Summary", "Trace", "TwoArmError", "Verdict", "load_config", "simulate", "summarize",
]
__version__ = "0.1.0"
