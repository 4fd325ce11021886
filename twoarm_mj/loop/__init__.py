"""The closed loop: one reference in Python, one fast path in C, and what they return.

:func:`simulate` runs a config (:mod:`~twoarm_mj.loop.simulation`): on the compiled loop
(:mod:`~twoarm_mj.loop.native`) for the built-in laws, on the reference loop
(:mod:`~twoarm_mj.loop.reference`) for any law; both read their parameters from one
:class:`~twoarm_mj.loop.params.LoopParams` and fill one :class:`~twoarm_mj.loop.trace.Trace`.
"""

from twoarm_mj.loop.divergence import Divergence
from twoarm_mj.loop.result import RunResult
from twoarm_mj.loop.simulation import Simulation, backend_for, simulate
from twoarm_mj.loop.trace import COLUMNS, Trace

__all__ = ["Divergence", "RunResult", "Simulation", "simulate", "backend_for", "COLUMNS", "Trace"]
