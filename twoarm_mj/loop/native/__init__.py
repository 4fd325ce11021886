"""The compiled loop: ``loop.c`` built against the installed MuJoCo on first use, loaded by ctypes.

:mod:`~twoarm_mj.loop.native.build` compiles and loads it, :mod:`~twoarm_mj.loop.native.layout`
declares the C/Python boundary, :mod:`~twoarm_mj.loop.native.single` runs one config and
:mod:`~twoarm_mj.loop.native.batch` many on MuJoCo's thread pool.
"""

import importlib

_LAZY = {"NativeResults": "batch", "run_batch": "batch", "NativeUnavailable": "build", "load": "build",
         "NativeLoop": "single"}
__all__ = list(_LAZY)


def __getattr__(name: str):  # submodules import on first use (and `python -m ...layout` finds it unimported)
    if name in _LAZY:
        value = getattr(importlib.import_module(f"twoarm_mj.loop.native.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'twoarm_mj.loop.native' has no attribute {name!r}")
