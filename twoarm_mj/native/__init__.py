"""The compiled loop: ``loop.c`` built against the installed MuJoCo on first use, loaded by ctypes.

``loop.c`` is the Python loop of :mod:`twoarm_mj.runner` and :mod:`twoarm_mj.batched` in C (the
same terms, laws, sensor model, limits and checks, equation by equation), so that a control step
costs little more than MuJoCo's own step. It is compiled once per MuJoCo version with the
system's C compiler (``$CC``, else ``cc``) against the headers and library that ship in the
``mujoco`` wheel, and cached in ``$TWOARM_MJ_CACHE`` (default ``~/.cache/twoarm-mj``).

``sim.backend`` chooses: ``native`` needs the compiled loop and fails with the compiler's
message without it; ``python`` runs the reference loop; ``auto`` (the default) runs native and
falls back to Python, with one notice on stderr, where no compiler is found. The two agree to
about 1e-12 (tests/test_native.py), not bit for bit: C and numpy round sums differently.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from twoarm_mj.config import Backend, Config, Law
from twoarm_mj.errors import UserFacingError
from twoarm_mj.scene import SceneIndex
from twoarm_mj.sensing import filter_alpha
from twoarm_mj.trace import COLUMNS, col

__all__ = ["NativeUnavailable", "RunStruct", "load", "use_native", "fill", "controller", "ptr"]

_SOURCE = Path(__file__).with_name("loop.c")
# no -ffast-math, and no fused multiply-adds: the same arithmetic as the Python loop's, on any CPU
_FLAGS = ("-O2", "-std=c11", "-ffp-contract=off", "-fPIC", "-shared")
# trace groups in loop.c's enum order
_GROUPS = ("time", "force", "force_dot", "error", "error_dot", "leader_pose", "tau_leader", "tau_follower",
           "leader_q", "leader_qd", "follower_q", "follower_qd", "follower_det", "force_meas", "sat_leader",
           "sat_follower")

_d, _i, _p = ctypes.c_double, ctypes.c_int, ctypes.c_void_p
_D = ctypes.POINTER(ctypes.c_double)


class RunStruct(ctypes.Structure):
    """``tm_run`` of loop.c, field for field (``tm_sizeof_run`` checks the layout)."""

    _fields_ = [
        ("qb", _i), ("qa", _i), ("vb", _i), ("va", _i), ("ctrl_b", _i * 3), ("ctrl_a", _i * 3),
        ("site_a", _i), ("site_g", _i), ("site_o", _i), ("body_a", _i), ("body_g", _i), ("ten_phi", _i),
        ("kpp", _d * 3), ("rest_phi", _d), ("ckpp", _d * 3), ("crest_phi", _d), ("yaw_b", _d),
        ("kpb", _d * 3), ("kdb", _d * 3), ("kpf", _d * 3), ("kdf", _d * 3),
        ("law", _i), ("nsub", _i), ("chunk_k0", _i),
        ("q_start", _d * 3), ("q_goal", _d * 3), ("q_init_a", _d * 3), ("move_time", _d),
        ("bias", _d * 3), ("alpha", _d), ("lim_b", _d * 3), ("lim_a", _d * 3),
        ("det_scale", _d), ("vmax", _d), ("fmax", _d), ("det_tol", _d),
        ("lengths", _d * 3), ("origin_b", _d * 2), ("half_object", _d), ("band", _d), ("noise_floor", _d),
        ("dist_b", _D), ("dist_a", _D), ("noise", _D), ("times", _D), ("q0", _D),
        ("cm", _p), ("cd", _p),
        ("rows", _D), ("ncol", _i), ("col", _i * len(_GROUPS)), ("trace_every", _i),
        ("kept", _D),
        ("k", _i), ("started", _i), ("det0_set", _i), ("filt_set", _i), ("alive", _i),
        ("det0", _d), ("f", _d * 3), ("fd", _d * 3),
        ("done", _i), ("code", _i), ("saturated", _i), ("last_f", _i), ("last_p", _i),
        ("warned", _i * 4), ("warn_info", _i * 4),
        ("value", _d), ("max_f", _d), ("max_track", _d), ("max_joint", _d), ("final_f", _d),
        ("final_track", _d), ("lambda_2", _d), ("peak", _d),
    ]


class NativeUnavailable(UserFacingError):
    """The compiled loop cannot be built or loaded here (the message says why)."""


def ptr(a: np.ndarray | None):
    """A double* into a C-contiguous float64 array (kept alive by the caller), or NULL."""
    if a is None:
        return None
    assert a.dtype == np.float64 and a.flags.c_contiguous
    return a.ctypes.data_as(_D)


def _mujoco_files() -> tuple[Path, Path]:
    root = Path(mujoco.__file__).parent
    libs = sorted(p for p in root.glob("libmujoco*") if p.suffix != ".a")
    if not (root / "include" / "mujoco" / "mujoco.h").is_file() or not libs:
        raise NativeUnavailable(f"the mujoco package at {root} ships no headers or library to build against")
    return root / "include", libs[0]


def _cache_dir() -> Path:
    if env := os.environ.get("TWOARM_MJ_CACHE"):
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "twoarm-mj"


def _build() -> Path:
    include, lib = _mujoco_files()
    cc = os.environ.get("CC", "cc")
    source = _SOURCE.read_bytes()
    stamp = f"{mujoco.__version__}|{lib}|{cc}|{' '.join(_FLAGS)}|{sys.platform}"
    key = hashlib.sha256(source + stamp.encode()).hexdigest()[:16]
    target = _cache_dir() / f"loop-{key}.so"
    if target.is_file():
        return target
    if shutil.which(cc) is None:
        raise NativeUnavailable(f"no C compiler ({cc!r}) on PATH to build the native loop; "
                                "install one or set sim.backend=python")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
    os.close(fd)
    cmd = [cc, *_FLAGS, "-I", str(include), str(_SOURCE), "-o", tmp, str(lib), f"-Wl,-rpath,{lib.parent}", "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise NativeUnavailable(f"building the native loop failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")
        os.replace(tmp, target)  # atomic: concurrent builders (Dask workers) race harmlessly
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


_LIB: ctypes.CDLL | None = None
_ERROR: NativeUnavailable | None = None
_WARNED = False


def load() -> ctypes.CDLL:
    """The compiled loop, built on first use; NativeUnavailable if that is impossible here."""
    global _LIB, _ERROR
    if _LIB is not None:
        return _LIB
    if _ERROR is not None:
        raise _ERROR
    try:
        path = _build()
    except NativeUnavailable as exc:
        _ERROR = exc
        raise
    except OSError as exc:  # e.g. a cache folder that cannot be written
        _ERROR = NativeUnavailable(f"building the native loop in {_cache_dir()} failed ({exc}); "
                                   "set TWOARM_MJ_CACHE to a writable folder, or sim.backend=python")
        raise _ERROR from None
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:  # a cached build that does not load
        _ERROR = NativeUnavailable(f"loading the native loop {path} failed: {exc}")
        raise _ERROR from None
    lib.tm_sizeof_run.restype = ctypes.c_int
    if lib.tm_sizeof_run() != ctypes.sizeof(RunStruct):
        _ERROR = NativeUnavailable("native loop layout mismatch (tm_run against RunStruct)")
        raise _ERROR
    lib.tm_run_steps.argtypes = [_p, _p, ctypes.POINTER(RunStruct), _i]
    lib.tm_run_steps.restype = _i
    lib.tm_batch_steps.argtypes = [_p, ctypes.POINTER(RunStruct), _i]
    lib.tm_batch_steps.restype = _i
    lib.tm_split_step.argtypes = [_p, _p]
    _LIB = lib
    return lib


def use_native(cfg: Config) -> bool:
    """Whether ``cfg`` runs on the compiled loop (``sim.backend``; see the module docstring)."""
    global _WARNED
    if cfg.sim.backend is Backend.PYTHON:
        return False
    try:
        load()
        return True
    except NativeUnavailable as exc:
        if cfg.sim.backend is Backend.NATIVE:
            raise
        if not _WARNED:
            print(f"twoarm-mj: running the Python loop ({exc})", file=sys.stderr)
            _WARNED = True
        return False


def fill(r: RunStruct, cfg: Config, model: mujoco.MjModel, ix: SceneIndex, q_start, q_goal, q_init_a,
         belief: Config | None = None) -> RunStruct:
    """Layout, gains, reference, sensing, limits and checks of one run, from its config."""
    r.qb, r.qa, r.vb, r.va = ix.qpos_b.start, ix.qpos_a.start, ix.dof_b.start, ix.dof_a.start
    r.ctrl_b[:], r.ctrl_a[:] = [int(i) for i in ix.ctrl_b], [int(i) for i in ix.ctrl_a]
    r.site_a, r.site_g, r.site_o = ix.site_ee_a, ix.site_grasp, ix.site_object
    r.body_a, r.body_g, r.ten_phi = ix.body_ee_a, ix.body_grasp, ix.tendon_phi
    r.kpp[:] = cfg.scene.gripper_stiffness
    r.rest_phi = float(model.tendon_lengthspring[ix.tendon_phi][0])
    r.ckpp[:] = (belief or cfg).scene.gripper_stiffness
    r.crest_phi = r.rest_phi
    r.yaw_b = math.radians(cfg.scene.leader_base.yaw_deg)
    r.kpb[:], r.kdb[:] = cfg.leader.kp, cfg.leader.kd
    r.kpf[:], r.kdf[:] = cfg.follower.kp, cfg.follower.kd
    r.law = 0 if cfg.follower.law is Law.PAPER else 1
    r.nsub = cfg.sim.substeps
    r.q_start[:], r.q_goal[:], r.q_init_a[:] = (list(map(float, v)) for v in (q_start, q_goal, q_init_a))
    r.move_time = cfg.task.move_time
    s, a = cfg.sensing, cfg.actuation
    r.bias[:] = s.force_bias
    r.alpha = -1.0 if (alpha := filter_alpha(cfg)) is None else alpha
    r.lim_b[:] = [math.inf] * 3 if a.leader_torque_limit is None else a.leader_torque_limit
    r.lim_a[:] = [math.inf] * 3 if a.follower_torque_limit is None else a.follower_torque_limit
    l1, l2, l3 = (link.length for link in cfg.scene.links)
    r.det_scale = 1.0 / (l1 * l2)
    r.vmax, r.fmax, r.det_tol = cfg.sim.max_joint_velocity, cfg.sim.max_force, cfg.sim.singular_tolerance
    r.lengths[:] = (l1, l2, l3)
    r.origin_b[:] = (cfg.scene.leader_base.x, cfg.scene.leader_base.y)
    r.half_object = cfg.scene.object.length / 2
    r.ncol = len(COLUMNS)
    r.col[:] = [col[g].start for g in _GROUPS]
    r.alive = 1
    r.max_f = r.max_track = r.max_joint = -math.inf
    r.last_f = r.last_p = -1
    r.lambda_2 = math.nan
    return r


def controller(r: RunStruct, cmodel: mujoco.MjModel, cdata: mujoco.MjData) -> None:
    """Point the run's controllers at their own model (``controller_model``); ``fill`` was given
    their config as ``belief``."""
    cix = SceneIndex.of(cmodel)
    layout = (r.qb, r.qa, r.vb, r.va, r.site_a, r.site_g, r.body_a, r.body_g, r.ten_phi)
    if layout != (cix.qpos_b.start, cix.qpos_a.start, cix.dof_b.start, cix.dof_a.start, cix.site_ee_a,
                  cix.site_grasp, cix.body_ee_a, cix.body_grasp, cix.tendon_phi):
        raise ValueError("the controllers' model must have the plant's layout (one MJCF, other values)")
    r.cm, r.cd = cmodel._address, cdata._address
    r.crest_phi = float(cmodel.tendon_lengthspring[cix.tendon_phi][0])
