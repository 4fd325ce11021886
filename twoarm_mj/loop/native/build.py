"""Building and loading ``loop.c`` and ``step.c``, and filling their run structure from a config.

The sources are compiled once per source, MuJoCo version, compiler and flags with the system's
C compiler (``$CC``, else ``cc``; split like a shell would, so ``CC="ccache gcc"`` works, and
the whole string is part of the cache key) against the headers and library that ship in the
``mujoco`` wheel, and cached in ``$TWOARM_MJ_CACHE`` (default ``~/.cache/twoarm-mj``).

A cached library is code this process will run, so it is loaded only when it is what we built:

* the cache folder must belong to this user and be writable by no one else (it is created with
  mode 0o700); the library and its digest must belong to this user, else NativeUnavailable;
* ``loop-<key>.so.sha256`` beside the library holds its sha256; a library that is empty, not a
  regular file, or whose digest is missing or differs (truncated, planted, half replaced by a
  concurrent builder) is rebuilt, never loaded.

A build goes to a temporary file in the cache folder, is refused if the compiler wrote nothing,
is loaded once from there, then renamed over ``loop-<key>.so`` and only then gets its digest
(written to a temporary file, fsynced, renamed). Concurrent builders (Dask workers) race
harmlessly: each rename is atomic, and a reader that finds a library and a digest that do not
match rebuilds. Before anything runs, the loader compares every field of ``tm_run`` as the
compiler laid it out (``tm_field``) with the ctypes side of
:mod:`~twoarm_mj.loop.native.layout`: offset, size and type.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import math
import os
import shlex
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from twoarm_mj.errors import UserFacingError
from twoarm_mj.laws.direct_force import FEEDFORWARDS
import twoarm_mj.loop.native.layout as layout
from twoarm_mj.loop.params import LoopParams

__all__ = ["NativeUnavailable", "load", "fill", "ptr", "check_layout"]

_HERE = Path(__file__).parent
_SOURCES = (_HERE / "loop.c", _HERE / "step.c", _HERE / "step.h")
# no -ffast-math, and no fused multiply-adds: the same arithmetic as the Python loop's, on any CPU
_FLAGS = ("-O2", "-std=c11", "-ffp-contract=off", "-fPIC", "-shared")

_D = ctypes.POINTER(ctypes.c_double)


class NativeUnavailable(UserFacingError):
    """The compiled loop cannot be built or loaded here (the message says why)."""


def ptr(a: np.ndarray | None):
    """A double* into a C-contiguous float64 array (kept alive by the caller), or NULL."""
    if a is None:
        return None
    if a.dtype != np.float64 or not a.flags.c_contiguous:
        raise ValueError(f"the native loop needs C-contiguous float64 arrays, got {a.dtype}")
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


_WHAT_TO_DO = "set TWOARM_MJ_CACHE to a folder only you can write, or sim.backend=python"


def _compiler() -> tuple[str, list[str]]:
    """``$CC`` (else ``cc``) as given, and as the argument list a shell would make of it."""
    cc = os.environ.get("CC", "").strip() or "cc"
    try:
        argv = shlex.split(cc)
    except ValueError as exc:
        raise NativeUnavailable(f"$CC={cc!r} is not a command line ({exc}); fix it, "
                                "or set sim.backend=python") from None
    return cc, argv or [""]


def _private_folder() -> Path:
    """The cache folder, created with mode 0o700 if missing; NativeUnavailable unless it is a
    folder of this user's that no one else can write (what is in it gets loaded as code)."""
    folder = _cache_dir()
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = os.stat(folder)  # mkdir has made sure it is a folder
    if st.st_uid != os.geteuid():
        raise NativeUnavailable(f"the native loop's cache folder {folder} belongs to another user "
                                f"(uid {st.st_uid}), so its libraries are not loaded; {_WHAT_TO_DO}")
    if st.st_mode & 0o022:
        raise NativeUnavailable(f"the native loop's cache folder {folder} can be written by others "
                                f"(mode {stat.S_IMODE(st.st_mode):o}), so its libraries are not loaded; "
                                f"run chmod go-w {folder}, or {_WHAT_TO_DO}")
    return folder


def _read_own(path: Path) -> bytes | None:
    """The bytes of ``path``; None where it is missing or not a regular file (a link, say);
    NativeUnavailable where it belongs to another user."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if st.st_uid != os.geteuid():
        raise NativeUnavailable(f"{path} in the native loop's cache belongs to another user (uid {st.st_uid}) "
                                f"and is not loaded; delete it, or {_WHAT_TO_DO}")
    return path.read_bytes() if stat.S_ISREG(st.st_mode) else None


def _digest_file(target: Path) -> Path:
    return target.with_name(target.name + ".sha256")


def _is_ours(target: Path) -> bool:
    """Whether ``target`` is a complete library whose digest beside it matches its bytes."""
    data = _read_own(target)
    if not data:
        return False
    recorded = _read_own(_digest_file(target))
    return recorded is not None and recorded.split()[:1] == [hashlib.sha256(data).hexdigest().encode()]


def _fsync_dir(folder: Path) -> None:
    """Make the renames in ``folder`` durable, where the platform and file system can."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        os.fsync(fd)
        os.close(fd)


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` all at once: a temporary file beside it, fsynced, renamed."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _open(path: Path) -> ctypes.CDLL:
    try:
        return ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeUnavailable(f"loading the native loop {path} failed ({exc}); delete it to rebuild, "
                                "or set sim.backend=python") from None


def _library() -> ctypes.CDLL:
    """The compiled loop, opened from the cache where a verified build is there, else built."""
    include, lib = _mujoco_files()
    cc, argv = _compiler()
    source = b"".join(p.read_bytes() for p in _SOURCES) + layout.header().encode()
    stamp = f"{mujoco.__version__}|{lib}|{cc}|{' '.join(_FLAGS)}|{sys.platform}"
    key = hashlib.sha256(source + stamp.encode()).hexdigest()[:16]
    target = _private_folder() / f"loop-{key}.so"
    if _is_ours(target):
        return _open(target)
    if shutil.which(argv[0]) is None:
        raise NativeUnavailable(f"no C compiler ({cc!r}) on PATH to build the native loop; "
                                "install one or set sim.backend=python")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}-", suffix=".so", dir=target.parent)
    os.close(fd)
    generated = tempfile.mkdtemp(dir=target.parent)  # run.h, written from layout.py
    (Path(generated) / "run.h").write_text(layout.header())
    cmd = [*argv, *_FLAGS, "-I", str(include), "-I", generated, "-I", str(_HERE), *map(str, _SOURCES[:2]),
           "-o", tmp, str(lib), f"-Wl,-rpath,{lib.parent}", "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise NativeUnavailable(f"building the native loop failed ({shlex.join(cmd)}):\n{proc.stderr.strip()}")
        if not os.path.isfile(tmp) or os.path.getsize(tmp) == 0:
            raise NativeUnavailable(f"the compiler {cc!r} succeeded but wrote no library (to {tmp}); "
                                    "set CC to a C compiler that links shared libraries, or sim.backend=python")
        os.chmod(tmp, 0o700)
        with open(tmp, "rb") as f:  # complete and on disk before it gets a name, then a digest
            digest = hashlib.sha256(f.read()).hexdigest()
            os.fsync(f.fileno())
        try:
            handle = ctypes.CDLL(tmp)  # the bytes just hashed; what does not load is not cached
        except OSError as exc:
            raise NativeUnavailable(f"the compiler {cc!r} wrote a library that does not load ({exc}); "
                                    "set CC to a working C compiler, or sim.backend=python") from None
        os.replace(tmp, target)  # library first, then its digest: a reader between the two rebuilds
        _write_atomic(_digest_file(target), f"{digest}  {target.name}\n")
        _fsync_dir(target.parent)
        return handle
    finally:
        shutil.rmtree(generated, ignore_errors=True)
        if os.path.exists(tmp):
            os.unlink(tmp)


def check_layout(lib: ctypes.CDLL, expected: list[tuple[str, int, int, int]]) -> None:
    """Raise NativeUnavailable unless ``lib``'s tm_run has ``expected`` fields (name, offset,
    size, kind), field by field, as :func:`~twoarm_mj.loop.native.layout.fields` lists them."""
    n = lib.tm_nfield()
    got = []
    for i in range(n):
        offset, size, kind = ctypes.c_int(), ctypes.c_int(), ctypes.c_int()
        name = lib.tm_field(i, ctypes.byref(offset), ctypes.byref(size), ctypes.byref(kind)).decode()
        got.append((name, offset.value, size.value, kind.value))
    for i in range(max(n, len(expected))):
        c_side = got[i] if i < n else None
        py_side = expected[i] if i < len(expected) else None
        if c_side != py_side:
            raise NativeUnavailable(f"native loop layout mismatch at field {i}: the library has {c_side}, "
                                    f"layout.py has {py_side} (name, offset, size, type)")


_LIB: ctypes.CDLL | None = None
_ERROR: NativeUnavailable | None = None


def load() -> ctypes.CDLL:
    """The compiled loop, built on first use; NativeUnavailable if that is impossible here."""
    global _LIB, _ERROR
    if _LIB is not None:
        return _LIB
    if _ERROR is not None:
        raise _ERROR
    try:
        lib = _library()
    except NativeUnavailable as exc:
        _ERROR = exc
        raise
    except OSError as exc:  # e.g. a cache folder that cannot be written
        _ERROR = NativeUnavailable(f"building the native loop in {_cache_dir()} failed ({exc}); "
                                   "set TWOARM_MJ_CACHE to a writable folder, or sim.backend=python")
        raise _ERROR from None
    lib.tm_nfield.restype = ctypes.c_int
    lib.tm_field.restype = ctypes.c_char_p
    lib.tm_field.argtypes = [ctypes.c_int] + [ctypes.POINTER(ctypes.c_int)] * 3
    try:
        check_layout(lib, layout.fields())
    except NativeUnavailable as exc:
        _ERROR = exc
        raise
    lib.tm_run_steps.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(layout.Run), ctypes.c_int]
    lib.tm_run_steps.restype = ctypes.c_int
    lib.tm_batch_steps.argtypes = [ctypes.c_void_p, ctypes.POINTER(layout.Run), ctypes.c_int]
    lib.tm_batch_steps.restype = ctypes.c_int
    lib.tm_split_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    _LIB = lib
    return lib


def fill(r: layout.Run, p: LoopParams, controller_data: mujoco.MjData | None = None) -> layout.Run:
    """The ``par`` part of ``r`` from a run's parameters; ``st`` and ``res`` at their start."""
    ix, par, cfg = p.index, r.par, p.cfg
    par.qb, par.qa, par.vb, par.va = ix.qpos_b.start, ix.qpos_a.start, ix.dof_b.start, ix.dof_a.start
    par.ctrl_b[:], par.ctrl_a[:] = ix.ctrl_b.tolist(), ix.ctrl_a.tolist()
    par.site_a, par.site_g, par.site_o = ix.site_ee_a, ix.site_grasp, ix.site_object
    par.body_a, par.body_g, par.ten_phi = ix.body_ee_a, ix.body_grasp, ix.tendon_phi
    par.steps, par.nsub = p.steps, p.substeps
    par.follower_law = list(FEEDFORWARDS).index(cfg.follower.law)
    par.kpp[:], par.rest_phi, par.yaw_b = p.kpp.tolist(), p.rest_phi, p.yaw_b
    par.controller_kpp[:], par.controller_rest_phi = p.controller_kpp.tolist(), p.controller_rest_phi
    par.kpb[:], par.kdb[:] = cfg.leader.kp, cfg.leader.kd
    par.kpf[:], par.kdf[:] = cfg.follower.kp, cfg.follower.kd
    par.q_start[:], par.q_init_a[:] = p.q_start.tolist(), p.q_init_a.tolist()
    par.bias[:], par.alpha = p.bias.tolist(), -1.0 if p.alpha is None else p.alpha
    par.limit_b[:], par.limit_a[:] = p.limit_b.tolist(), p.limit_a.tolist()
    par.det_scale, par.vmax, par.fmax, par.det_tol = p.det_scale, p.vmax, p.fmax, p.det_tol
    par.lengths[:] = [link.length for link in cfg.scene.links]
    par.origin_b[:] = (cfg.scene.leader_base.x, cfg.scene.leader_base.y)
    par.half_object = cfg.scene.object.length / 2
    if p.controller_model is not None:
        par.controller_model, par.controller_data = p.controller_model._address, controller_data._address
    r.st.alive = 1
    r.res.max_f = r.res.max_track = r.res.max_joint = -math.inf
    r.res.last_f = r.res.last_p = -1
    r.res.max_level = r.res.tail_max = -math.inf
    return r
