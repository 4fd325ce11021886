"""Control laws: the built-in ones by name, or a researcher's own as ``package.module:Name``.

``leader.law`` and ``follower.law`` name a law; a law of your own is a class implementing
:class:`~twoarm_mj.laws.protocol.Law`, imported from ``package.module`` (the current folder is
searched first, as ``python -m`` does) and called with the section's ``params`` as keyword
arguments. The built-ins are ``computed_torque`` (leader, Eqs. 8-10) and ``paper`` and
``decoupled`` (follower, Eqs. 15-17); they take their gains from ``kp`` and ``kd`` and run on
the compiled loop where one is available (:mod:`twoarm_mj.loop.native`).
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from typing import Any

from twoarm_mj.errors import ConfigError
from twoarm_mj.laws.computed_torque import ComputedTorque
from twoarm_mj.laws.direct_force import FEEDFORWARDS, DirectForce
from twoarm_mj.laws.protocol import Law, RunInfo, Step

__all__ = ["Law", "Step", "RunInfo", "BUILTIN", "make_laws", "check_laws", "builtin_laws", "load_class"]

BUILTIN = {
    "leader": {"computed_torque": lambda sec: ComputedTorque(sec.kp, sec.kd)},
    "follower": {name: (lambda sec, name=name: DirectForce(sec.kp, sec.kd, name)) for name in FEEDFORWARDS},
}


def builtin_laws(cfg) -> bool:
    """Whether both of ``cfg``'s laws are built-in (and so can run on the compiled loop)."""
    return cfg.leader.law in BUILTIN["leader"] and cfg.follower.law in BUILTIN["follower"]


def load_class(ref: str) -> Any:
    """The object ``package.module:Name`` refers to; ``ImportError``/``AttributeError`` if none."""
    module, _, name = ref.partition(":")
    cwd = os.getcwd()
    if cwd not in sys.path:
        sys.path.insert(0, cwd)  # as `python -m` would: laws beside the user's configs come first
    return getattr(importlib.import_module(module), name)


def _make(arm: str, section) -> Any:
    ref = section.law
    builtins = BUILTIN[arm]
    if ref in builtins:
        return builtins[ref](section)
    return load_class(ref)(**section.params)


def make_laws(cfg) -> tuple[Law, Law]:
    """Fresh (leader, follower) law objects for one run of ``cfg`` (checked by :func:`check_laws`)."""
    return _make("leader", cfg.leader), _make("follower", cfg.follower)


def _problem(arm: str, section) -> str | None:
    """What is wrong with one arm's law reference, or None."""
    ref, builtins = section.law, BUILTIN[arm]
    allowed = f"{', '.join(builtins)}, or package.module:Name of a law of your own"
    if ":" not in ref:
        if ref not in builtins:
            return f"{arm}.law: got {ref!r}; must be one of {allowed}"
        if section.params:
            return (f"{arm}.params: got {sorted(section.params)}; the built-in law {ref!r} takes no params "
                    f"(its gains are {arm}.kp and {arm}.kd)")
        return None
    try:
        cls = load_class(ref)
    except ImportError as exc:
        return f"{arm}.law: got {ref!r}; module {ref.partition(':')[0]!r} cannot be imported ({exc})"
    except AttributeError:
        return f"{arm}.law: got {ref!r}; module {ref.partition(':')[0]!r} has no {ref.partition(':')[2]!r}"
    if not callable(getattr(cls, "torque", None)):
        return f"{arm}.law: got {ref!r}; it has no torque(step) method (the protocol of twoarm_mj.laws.Law)"
    try:
        inspect.signature(cls).bind(**section.params)
    except TypeError as exc:
        try:
            accepted = ", ".join(inspect.signature(cls).parameters) or "none"
        except (TypeError, ValueError):
            accepted = "?"
        return f"{arm}.params: {exc} ({ref} takes: {accepted})"
    except ValueError:
        pass  # no signature to check against (a builtin callable): the call below tells
    try:
        cls(**section.params)
    except Exception as exc:  # noqa: BLE001 - the user's constructor; report, don't crash
        return f"{arm}.params: {ref}({', '.join(f'{k}={v!r}' for k, v in section.params.items())}) " \
               f"raised {type(exc).__name__}: {exc}"
    return None


def check_laws(cfg) -> None:
    """Raise ConfigError naming the key, the value and what was expected for a bad law reference."""
    problems = [p for arm in ("leader", "follower") if (p := _problem(arm, getattr(cfg, arm))) is not None]
    if not problems and cfg.sim.backend.value == "native" and not builtin_laws(cfg):
        problems.append(f"sim.backend: got native; the compiled loop runs only the built-in laws (leader.law "
                        f"{cfg.leader.law}, follower.law {cfg.follower.law}): use auto or python")
    if problems:
        raise ConfigError(problems)
