"""twoarm-mj: the two-arm leader/follower force-position testbed in MuJoCo.

Example::

    from twoarm_mj import load_config, simulate, summarize
    result = simulate(load_config("configs/fig3_critical.yaml"))
    summarize(result).verdict   # 'converged'
"""

from twoarm_mj.config import Config, Law, load_config
from twoarm_mj.errors import ConfigError, TwoArmError
from twoarm_mj.metrics import Summary, Verdict, summarize
from twoarm_mj.runner import Divergence, RunResult, Simulation, simulate
from twoarm_mj.trace import COLUMNS, Trace

__all__ = [
    "COLUMNS", "Config", "ConfigError", "Divergence", "Law", "RunResult", "Simulation", "Summary",
    "Trace", "TwoArmError", "Verdict", "load_config", "simulate", "summarize",
]
__version__ = "0.1.0"
