"""The closed loop: one reference in Python, one fast path in C, and what they return.

:func:`simulate` runs a config (:mod:`~twoarm_mj.loop.simulation`): on the compiled loop
(:mod:`~twoarm_mj.loop.native`) for the built-in laws, on the reference loop
(:mod:`~twoarm_mj.loop.reference`) for any law; both read their parameters from one
:class:`~twoarm_mj.loop.params.LoopParams` and fill one :class:`~twoarm_mj.loop.trace.Trace`.
"""

import importlib

_LAZY = {"Divergence": "divergence", "RunResult": "result", "Simulation": "simulation", "simulate": "simulation",
         "backend_for": "simulation", "COLUMNS": "trace", "Trace": "trace"}
__all__ = list(_LAZY)


def __getattr__(name: str):  # submodules import on first use, so that importing one does not import all
    if name in _LAZY:
        value = getattr(importlib.import_module(f"twoarm_mj.loop.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'twoarm_mj.loop' has no attribute {name!r}")
