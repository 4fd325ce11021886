"""Shared fixtures: configs, and runs cached per session so each scenario is simulated once."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from twoarm_mj.model.loading import load_config
from twoarm_mj.loop import RunResult, simulate

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


@functools.lru_cache(maxsize=None)
def run_config(name: str, sets: tuple[str, ...] = ()) -> RunResult:
    """Simulate ``configs/<name>.yaml`` with overrides, once per session."""
    return simulate(load_config(ROOT / "configs" / f"{name}.yaml", list(sets)))


@functools.lru_cache(maxsize=None)
def run_file(path: Path, sets: tuple[str, ...] = ()) -> RunResult:
    """Simulate a config file with overrides, once per session."""
    return simulate(load_config(path, list(sets)))


@pytest.fixture
def root() -> Path:
    return ROOT
