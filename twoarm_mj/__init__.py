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

import importlib
from typing import TYPE_CHECKING

from twoarm_mj.errors import ConfigError, TwoArmError
# Public names and the module that defines each: imported on first use (PEP 562), so that
# ``import twoarm_mj`` and the CLI's ``--help`` do not pay for MuJoCo, pydantic or pyarrow.
_LAZY = {
    "Summary": "twoarm_mj.analysis.metrics", "Verdict": "twoarm_mj.analysis.metrics",
    "summarize": "twoarm_mj.analysis.metrics",
    "Evaluation": "twoarm_mj.analysis.evaluate", "evaluate": "twoarm_mj.analysis.evaluate",
    "Law": "twoarm_mj.laws.protocol", "RunInfo": "twoarm_mj.laws.protocol", "Step": "twoarm_mj.laws.protocol",
    "COLUMNS": "twoarm_mj.loop.trace", "Trace": "twoarm_mj.loop.trace",
    "Divergence": "twoarm_mj.loop.divergence", "RunResult": "twoarm_mj.loop.result",
    "Simulation": "twoarm_mj.loop.simulation", "simulate": "twoarm_mj.loop.simulation",
    "Config": "twoarm_mj.model.config", "load_config": "twoarm_mj.model.loading",
    "write_run": "twoarm_mj.io.rundir", "read_run": "twoarm_mj.io.rundir", "StoredRun": "twoarm_mj.io.rundir",
}

__all__ = sorted([*_LAZY, "ConfigError", "TwoArmError", "__version__"])


def __getattr__(name: str):
    if name == "__version__":  # one source: the installed package's metadata (pyproject.toml)
        from twoarm_mj.io.provenance import version
        return version()
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # once imported, a plain attribute
        return value
    raise AttributeError(f"module 'twoarm_mj' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:  # for type checkers and editors: the same names, eagerly
    from twoarm_mj.analysis.evaluate import Evaluation, evaluate
    from twoarm_mj.analysis.metrics import Summary, Verdict, summarize
    from twoarm_mj.io.rundir import StoredRun, read_run, write_run
    from twoarm_mj.laws.protocol import Law, RunInfo, Step
    from twoarm_mj.loop.divergence import Divergence
    from twoarm_mj.loop.result import RunResult
    from twoarm_mj.loop.simulation import Simulation, simulate
    from twoarm_mj.loop.trace import COLUMNS, Trace
    from twoarm_mj.model.config import Config
    from twoarm_mj.model.loading import load_config
