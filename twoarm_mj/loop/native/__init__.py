"""The compiled loop: ``loop.c`` built against the installed MuJoCo on first use, loaded by ctypes.

:mod:`~twoarm_mj.loop.native.build` compiles and loads it, :mod:`~twoarm_mj.loop.native.layout`
declares the C/Python boundary, :mod:`~twoarm_mj.loop.native.single` runs one config and
:mod:`~twoarm_mj.loop.native.batch` many on MuJoCo's thread pool.
"""

from twoarm_mj.loop.native.batch import NativeResults, run_batch
from twoarm_mj.loop.native.build import NativeUnavailable, load
from twoarm_mj.loop.native.single import NativeLoop

__all__ = ["NativeUnavailable", "NativeResults", "load", "NativeLoop", "run_batch"]
