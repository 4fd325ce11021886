"""The compiled loop's cache (twoarm_mj/loop/native/build.py): only what we built gets loaded.

Each test works in its own ``$TWOARM_MJ_CACHE`` and resets the module's memory of an earlier
load (``build._LIB``, ``build._ERROR``, ``simulation._NOTICED``), like ``no_compiler`` in
test_native.py. Loads that could crash the process (a truncated library: SIGBUS) run in a
subprocess, so that a crash is a failed test rather than a dead test session.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from twoarm_mj import cli
from twoarm_mj.loop import Simulation, simulation
from twoarm_mj.loop.native import build, layout
from twoarm_mj.model.loading import load_config

LOAD = "from twoarm_mj.loop.native import build; lib = build.load(); print(lib.tm_nfield())"
OTHER_UID = 65534  # nobody


def _env(cache: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    return {**env, "TWOARM_MJ_CACHE": str(cache), **extra}


@pytest.fixture(scope="session")
def template(tmp_path_factory) -> Path:
    """A cache holding one good build with the default compiler, made once, to copy from."""
    cache = tmp_path_factory.mktemp("template") / "cache"
    subprocess.run([sys.executable, "-c", LOAD], env=_env(cache), check=True, capture_output=True)
    return cache


@pytest.fixture
def cache(monkeypatch, tmp_path) -> Path:
    """An empty cache folder for this test (not created yet), the default compiler, no load yet."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("TWOARM_MJ_CACHE", str(folder))
    monkeypatch.delenv("CC", raising=False)
    for module, name, value in ((build, "_LIB", None), (build, "_ERROR", None), (simulation, "_NOTICED", False)):
        monkeypatch.setattr(module, name, value)
    return folder


def _fill(cache: Path, template: Path) -> Path:
    """Copy the template's build into ``cache``; the library's path."""
    shutil.copytree(template, cache)
    (lib,) = cache.glob("loop-*.so")
    return lib


def _libraries(cache: Path) -> list[Path]:
    return sorted(cache.glob("loop-*.so"))


def _assert_sealed(lib: Path) -> None:
    """``lib`` is a complete build with its digest beside it, and nothing half-done is left."""
    data = lib.read_bytes()
    assert data and data[:4] == b"\x7fELF"
    digest = lib.with_name(lib.name + ".sha256").read_text().split()[0]
    assert digest == hashlib.sha256(data).hexdigest()
    assert not [p.name for p in lib.parent.iterdir() if p.name.startswith(".") or p.is_dir()]


def _as_other_user(monkeypatch, path: Path) -> None:
    """Make ``path`` belong to another user: for real where we are root, else as stat sees it."""
    if os.geteuid() == 0:
        os.chown(path, OTHER_UID, OTHER_UID, follow_symlinks=False)
        return
    for name in ("stat", "lstat"):
        real = getattr(os, name)

        def fake(p, *args, _real=real, **kwargs):
            st = _real(p, *args, **kwargs)
            if os.path.abspath(os.fspath(p)) != str(path):
                return st
            fields = list(st[:10])
            fields[4] = os.geteuid() + 1
            return os.stat_result(fields)

        monkeypatch.setattr(os, name, fake)


def test_a_verified_cached_library_is_loaded_without_compiling(cache, template, monkeypatch):
    lib = _fill(cache, template)
    before = lib.stat().st_mtime_ns

    def no_compiler(*args, **kwargs):
        raise AssertionError("compiled although a verified build was cached")

    monkeypatch.setattr(build.subprocess, "run", no_compiler)
    assert build.load().tm_nfield() == len(layout.fields())
    assert lib.stat().st_mtime_ns == before


def test_a_truncated_cached_library_is_rebuilt_not_loaded(cache, template):
    lib = _fill(cache, template)
    good = lib.read_bytes()
    lib.write_bytes(good[: len(good) // 2])
    res = subprocess.run([sys.executable, "-c", LOAD], env=_env(cache), capture_output=True, text=True, check=False)
    assert res.returncode == 0, (res.returncode, res.stderr[-2000:])  # a SIGBUS is -7
    assert res.stdout.strip() == str(len(layout.fields()))
    assert _libraries(cache) == [lib] and len(lib.read_bytes()) > len(good) // 2
    _assert_sealed(lib)


def _planted_library(tmp_path: Path, marker: Path) -> bytes:
    """A real shared library whose constructor writes ``marker`` when it is loaded."""
    src = tmp_path / "planted.c"
    src.write_text('#include <stdio.h>\n'
                   '__attribute__((constructor)) static void planted(void) {\n'
                   '    FILE *f = fopen(MARKER, "w");\n'
                   '    if (f) { fputs("the planted constructor ran", f); fclose(f); }\n'
                   '}\n')
    out = tmp_path / "planted.so"
    subprocess.run(["cc", "-shared", "-fPIC", f'-DMARKER="{marker}"', str(src), "-o", str(out)], check=True)
    return out.read_bytes()


@pytest.mark.parametrize("case", ["empty", "arbitrary bytes", "planted library, good digest kept",
                                  "planted library, no digest", "planted digest too", "no digest (older build)"])
def test_a_cached_file_that_is_not_what_we_built_is_rebuilt_not_loaded(cache, template, tmp_path, case):
    lib = _fill(cache, template)
    digest = lib.with_name(lib.name + ".sha256")
    marker = tmp_path / "marker"
    planted = b""
    if case == "arbitrary bytes":
        planted = os.urandom(40_000)
    elif case.startswith("planted"):
        planted = _planted_library(tmp_path, marker)
    if case != "no digest (older build)":
        lib.write_bytes(planted)
    if case in ("planted library, no digest", "no digest (older build)"):
        digest.unlink(missing_ok=True)
    if case == "planted digest too":  # a digest, but of other bytes than the library's
        digest.write_text(hashlib.sha256(b"something else").hexdigest() + "  " + lib.name + "\n")
    loaded = build.load()
    assert not marker.exists(), "the planted library's constructor ran"
    assert loaded.tm_nfield() == len(layout.fields())
    assert _libraries(cache) == [lib] and lib.read_bytes() != planted
    _assert_sealed(lib)


def test_a_compiler_that_writes_nothing_is_refused_and_nothing_is_cached(cache, monkeypatch):
    monkeypatch.setenv("CC", "true")
    for _ in range(2):  # the second try compiles again: nothing was kept
        monkeypatch.setattr(build, "_ERROR", None)
        with pytest.raises(build.NativeUnavailable, match=r"the compiler 'true' succeeded but wrote no library"):
            build.load()
        assert list(cache.iterdir()) == []


@pytest.mark.parametrize("cc", ["env cc", "cc -DTWOARM_MJ_EXTRA=1"])
def test_cc_with_arguments_is_split_and_keyed_on_the_whole_string(cache, template, monkeypatch, cc):
    plain = _fill(cache, template)
    monkeypatch.setenv("CC", cc)
    assert build.load().tm_nfield() == len(layout.fields())
    (ours,) = [p for p in _libraries(cache) if p != plain]  # another key than plain cc's
    _assert_sealed(ours)


def test_a_new_cache_folder_is_made_private(cache, monkeypatch, tmp_path):
    folder = tmp_path / "deep" / "er" / "cache"
    monkeypatch.setenv("TWOARM_MJ_CACHE", str(folder))
    build.load()
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    _assert_sealed(*_libraries(folder))


@pytest.mark.parametrize("mode", [0o775, 0o757, 0o1777])
def test_a_cache_folder_others_can_write_is_refused_naming_it(cache, template, mode):
    _fill(cache, template)
    cache.chmod(mode)
    with pytest.raises(build.NativeUnavailable, match="can be written by others") as info:
        build.load()
    message = str(info.value)
    assert str(cache) in message and "TWOARM_MJ_CACHE" in message and "sim.backend=python" in message


def test_a_cache_folder_of_another_user_is_refused_naming_it(cache, template, monkeypatch):
    _fill(cache, template)
    cache.chmod(0o755)
    _as_other_user(monkeypatch, cache)
    with pytest.raises(build.NativeUnavailable, match="belongs to another user") as info:
        build.load()
    assert str(cache) in str(info.value) and "TWOARM_MJ_CACHE" in str(info.value)


@pytest.mark.parametrize("which", ["library", "digest"])
def test_a_cached_file_of_another_user_is_refused_naming_it(cache, template, monkeypatch, which):
    lib = _fill(cache, template)
    path = lib if which == "library" else lib.with_name(lib.name + ".sha256")
    _as_other_user(monkeypatch, path)
    with pytest.raises(build.NativeUnavailable, match="belongs to another user") as info:
        build.load()
    assert str(path) in str(info.value) and "delete it" in str(info.value)


def test_an_unsafe_cache_falls_back_for_auto_with_one_notice_and_fails_native(cache, template, tmp_path,
                                                                              root, capsys):
    _fill(cache, template)
    cache.chmod(0o777)
    auto = load_config(None, ["sim.duration=0.01"])
    for _ in range(2):
        assert Simulation(auto).run().backend == "python"
    err = capsys.readouterr().err
    assert err.count("running the Python loop") == 1 and str(cache) in err
    out = tmp_path / "run"
    res = CliRunner().invoke(cli.app, ["run", str(root / "configs/fig3_critical.yaml"), "--out", str(out),
                                       "--set", "sim.backend=native", "--set", "sim.duration=0.01"])
    assert res.exit_code == 1
    assert "can be written by others" in res.output and str(cache) in res.output
    assert "Traceback" not in res.output and not out.exists()


def test_concurrent_builders_leave_one_library_and_its_matching_digest(cache):
    procs = [subprocess.Popen([sys.executable, "-c", LOAD], env=_env(cache), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(6)]
    results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    for rc, out, err in results:
        assert rc == 0 and out.strip() == str(len(layout.fields())), err[-2000:]
    (lib,) = _libraries(cache)
    _assert_sealed(lib)


def test_the_layout_module_prints_the_header_the_build_writes_and_warns_of_nothing():
    done = subprocess.run([sys.executable, "-W", "error", "-m", "twoarm_mj.loop.native.layout"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert done.stdout == layout.header()
