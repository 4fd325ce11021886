"""A sweep's points, made when they are needed: point i's axis values from its index, its
config from the base resolved once.

A 100,000-point sweep holds its axes (a few lists, or the random samples' columns) and one
chunk's configs at a time, never a Config per point. A point's config is the base (the file
read and ``set`` and ``integrator`` applied, once per sweep) plus its axis values, validated
as a config file is (about 0.09 ms); the checks that read only the scene and the task, or only
the laws, run once per distinct value (:func:`twoarm_mj.model.loading.validate`).
"""

from __future__ import annotations

import copy
import hashlib
import math
import pickle
import re
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from twoarm_mj.errors import ConfigError, short_repr
from twoarm_mj.model.config import Config
from twoarm_mj.model.loading import resolve, set_key, validate
from twoarm_mj.sweep.spec import MAX_POINTS, SweepSpec, check_columns

__all__ = ["Lazy", "Points", "PointConfigs", "expand_points", "point_configs", "check_points", "MAX_FAILED"]

MAX_FAILED = 1000  # points a bad sweep is checked at before it is reported
_GOT = re.compile(r"got .*?; ")


def _axis_values(key: str, spec: Any) -> list:
    if isinstance(spec, list):
        if not spec:
            raise ConfigError([f"grid.{key}: no values"])
        return spec
    if isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ("linspace", "logspace"):
        kind, args = next(iter(spec.items()))
        numbers = isinstance(args, list) and len(args) == 3 and all(isinstance(a, (int, float)) for a in args)
        if not (numbers and float(args[2]).is_integer() and 1 <= args[2] <= MAX_POINTS):
            raise ConfigError([f"grid.{key}: {kind} needs [start, stop, count] with 1 <= count <= "
                               f"{MAX_POINTS:,}, got {short_repr(args)}"])
        fn = np.linspace if kind == "linspace" else np.geomspace
        try:
            return [float(f"{v:.12g}") for v in fn(args[0], args[1], int(args[2]))]  # no 0.39999999999999997
        except ValueError as exc:  # geomspace through zero
            raise ConfigError([f"grid.{key}: {kind} {short_repr(args)}: {exc}"]) from None
    raise ConfigError([f"grid.{key}: got {short_repr(spec)}; give a list of values or {{linspace: [a, b, n]}}"])


class Points:
    """The axis values of a sweep's points, by index, in a fixed order (a grid's first axis
    slowest; random samples drawn from the seed once, as columns)."""

    def __init__(self, spec: SweepSpec):
        if (spec.grid is None) == (spec.random is None):
            raise ConfigError(["sweep: give exactly one of grid or random"])
        self._grid: list[list] | None = None
        self._columns: dict[str, np.ndarray] = {}
        if spec.grid is not None:
            self.keys = list(spec.grid)
            check_columns(self.keys)
            self._grid = [_axis_values(k, spec.grid[k]) for k in self.keys]
            if (n := math.prod(len(v) for v in self._grid)) > MAX_POINTS:
                raise ConfigError([f"sweep: grid makes {n:,} points ({' x '.join(str(len(v)) for v in self._grid)}); "
                                   f"at most {MAX_POINTS:,} are allowed"])
            self._n = n
            return
        r = spec.random
        if r.samples > MAX_POINTS:
            raise ConfigError([f"random.samples: got {r.samples:,}; at most {MAX_POINTS:,} are allowed"])
        rng = np.random.default_rng(r.seed)
        self.keys = list(r.axes)
        check_columns(self.keys)
        for key in self.keys:
            kind, args = next(iter(r.axes[key].items()))
            if kind == "uniform":
                self._columns[key] = rng.uniform(args[0], args[1], r.samples)
            elif kind == "loguniform":
                self._columns[key] = np.exp(rng.uniform(np.log(args[0]), np.log(args[1]), r.samples))
            else:
                self._columns[key] = np.asarray(args, dtype=object)[rng.integers(0, len(args), r.samples)]
        self._n = r.samples

    def __len__(self) -> int:
        return self._n

    @property
    def shape(self) -> tuple[int, ...]:
        """The grid's axis lengths (a grid only)."""
        return tuple(len(axis) for axis in self._grid)

    def __getitem__(self, i: int) -> dict[str, Any]:
        """{key: value} of point ``i``."""
        if not 0 <= i < self._n:
            raise IndexError(i)
        if self._grid is None:
            return {k: _plain(self._columns[k][i]) for k in self.keys}
        values = {}
        for key, axis in zip(reversed(self.keys), reversed(self._grid)):  # the last axis fastest
            i, j = divmod(i, len(axis))
            values[key] = axis[j]
        return {k: values[k] for k in self.keys}


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def expand_points(spec: SweepSpec) -> tuple[list[str], list[dict[str, Any]]]:
    """The axis keys and one {key: value} per point, in a fixed order (all of them: for small
    sweeps and tests; a sweep itself uses :class:`Points`)."""
    points = Points(spec)
    return points.keys, [points[i] for i in range(len(points))]


class PointConfigs:
    """Configs of a sweep's points: the base resolved once, each point's axis values set on it."""

    def __init__(self, spec: SweepSpec, sweep_dir: Path):
        preset = [f"sim.integrator={spec.integrator.value}"] if spec.integrator is not None else []
        self.base_path = (Path(sweep_dir) / spec.base).resolve()
        if not self.base_path.is_file():
            what = "a folder, not a config file" if self.base_path.is_dir() else "no such file"
            raise ConfigError([f"sweep.base: got {spec.base!r}; {what} ({self.base_path}; a relative base is "
                               "taken from the sweep file's folder)"])
        self._resolved = pickle.dumps(resolve(self.base_path, [*spec.set, *preset]))  # YAML's dates too
        self.base = validate(pickle.loads(self._resolved))  # a bad base: its own errors

    def __call__(self, values: dict[str, Any]) -> Config:
        data = pickle.loads(self._resolved)
        problems = [p for key, value in values.items()  # a copy of each value: axes may overlap
                    if (p := set_key(data, key, copy.deepcopy(value) if isinstance(value, (list, dict)) else value))
                    is not None]
        if problems:
            raise ConfigError(problems)
        return validate(data)


def check_points(points: Points, make: PointConfigs, chunks: list[range]) -> list[str]:
    """Validate every point, one at a time (memory: one config), and return each chunk's
    fingerprint, a hash of its points' fully resolved configs. ConfigError lists each problem
    once, with the first point that has it and how many more do."""
    prints, problems, failed = [], {}, 0
    for ids in chunks:
        digest = hashlib.sha256()
        for i in ids:
            values = points[i]
            try:
                digest.update(make(values).model_dump_json().encode())
            except ConfigError as exc:
                failed += 1
                _note(problems, i, values, exc)
                if failed >= MAX_FAILED:
                    break
        prints.append(digest.hexdigest()[:16])
        if failed >= MAX_FAILED:
            break
    if problems:
        raise ConfigError([_one_line(where, failed >= MAX_FAILED) for where in problems.values()])
    return prints


def point_configs(spec: SweepSpec, sweep_dir: Path, points: list[dict]) -> list[Config]:
    """Validated configs of the given points (for small sweeps and tests); problems as in
    :func:`check_points`."""
    make, out, problems = PointConfigs(spec, sweep_dir), [], {}
    for i, values in enumerate(points):
        try:
            out.append(make(values))
        except ConfigError as exc:
            _note(problems, i, values, exc)
    if problems:
        raise ConfigError([_one_line(where, False) for where in problems.values()])
    return out


def _note(problems: dict, i: int, values: dict, exc: ConfigError) -> None:
    """File point ``i``'s problems under what they say whatever the value ("key: got X; rule" ->
    "key: rule"), so that each is reported once."""
    for line in exc.problems:
        problems.setdefault(_GOT.sub("", line), []).append((i, values, line))


def _one_line(where: list, stopped: bool) -> str:
    """A problem of a sweep in one line: the first point that has it, and how many more do."""
    i, params, line = where[0]
    more = len(where) - 1
    tail = f"; the same at {more}{'+' if stopped else ''} more point{'s' if more > 1 else ''}" if more else ""
    return f"point {i} ({short_repr(params, 120)}): {line}{tail}"


class Lazy:
    """``n`` chunks' configs, made as they are iterated: a sweep's memory is O(chunk)."""

    def __init__(self, n: int, make: Callable[[], Iterable]):
        self.n, self.make = n, make

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        return iter(self.make())
