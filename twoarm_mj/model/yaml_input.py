"""Reading YAML a user gave (config and sweep files, ``--set`` values), safe against hostile or
careless input: alias bombs, huge, deep or recursive documents, duplicate keys, directories,
unreadable and binary files are refused, before anything is built, with a :class:`ConfigError`
naming the file or the ``--set`` key, what it holds and the cap.

The loader is YAML's safe one, taught that ``1e8`` is a float (YAML 1.2; PyYAML's YAML 1.1
reads it as a string).
"""

from __future__ import annotations

import re
import stat
from pathlib import Path
from typing import Any

import yaml

from twoarm_mj.errors import MAX_PROBLEMS, ConfigError, short_repr as _short

__all__ = ["load_yaml", "read_yaml_file", "yaml_reason", "MAX_FILE_BYTES", "MAX_NODES", "MAX_ALIASES", "MAX_DEPTH"]

MAX_FILE_BYTES = 4 * 2**20  # a config or sweep file; the shipped ones are about 1 KB
MAX_NODES = 100_000         # values once aliases are expanded: a sweep axis of 10^5 values fits
MAX_ALIASES = 1_000         # *name references; a config shares a handful of blocks at most
MAX_DEPTH = 64              # nesting levels; configs use about 5, PyYAML's own recursion ~300
_EXPANDED = "values once aliases (*name) are expanded"


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # libyaml where PyYAML has it
    """yaml.SafeLoader that also reads exponents without a sign or a dot (1e8, 2.5e3) as floats."""


_Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                              re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))


def load_yaml(text: str, where: str = "YAML") -> Any:
    """YAML text to Python, with the loader of config files and --set values.

    Hostile or careless input is refused before anything is built: the parser's events are
    counted first (values, aliases, nesting; none kept), then :func:`_check_graph` walks the
    composed nodes. Each problem line starts with ``where`` (``config: 'x.yaml'``, ``--set kp``).

    Raises:
        ConfigError: over a cap, recursive, a key given twice, or a value that cannot be built.
        yaml.YAMLError: not valid YAML.
    """
    nodes = aliases = depth = 0
    for event in yaml.parse(text, Loader=_Loader):
        nodes += isinstance(event, yaml.NodeEvent)  # a scalar, an alias or a collection
        aliases += isinstance(event, yaml.AliasEvent)
        depth += isinstance(event, yaml.CollectionStartEvent) - isinstance(event, yaml.CollectionEndEvent)
        _refuse_over(where, (nodes, MAX_NODES, _EXPANDED), (aliases, MAX_ALIASES, "aliases (*name)"),
                     (depth, MAX_DEPTH, "levels of nesting"))
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        return None if node is None else loader.construct_document(_check_graph(loader, node, where))
    except (ValueError, OverflowError, KeyError, AttributeError) as exc:  # !!int of 5000 digits, !!bool maybe
        why = str(exc.args[0] if exc.args else exc)[:100]
        raise ConfigError([f"{where}: a value cannot be built ({why})"]) from None
    finally:
        loader.dispose()


def _refuse_over(where: str, *checks: tuple[int, int, str]) -> None:
    """Raise a ConfigError for the first ``(count, cap, what)`` whose count is over its cap."""
    for count, cap, what in checks:
        if count > cap:
            raise ConfigError([f"{where}: more than {cap:,} {what}; at most {cap:,} are allowed"])


def _check_graph(loader: _Loader, root: yaml.Node, where: str) -> yaml.Node:
    """``root``, if it holds at most MAX_NODES values and MAX_DEPTH levels once aliases are
    expanded, no node inside itself, and no key twice in a mapping (a key merged in by ``<<``
    may be overridden); else a ConfigError.

    One iterative walk enters each node once (an alias shares its anchor's node) and keeps each
    node's expanded size and height, so a bomb of 10^9 values costs only as much as its lines.
    """
    done: dict[int, tuple[int, int]] = {}  # id(node) -> (size, height) with aliases expanded
    entered: set[int] = set()  # walked into and not yet left: met again, it holds itself
    dups: list[tuple[yaml.Node, yaml.Node, Any]] = []  # (key, its first use, the mapping's path)
    stack: list[tuple[yaml.Node, Any, bool]] = [(root, None, False)]  # paths are (parent, part) links
    while stack:
        node, path, leaving = stack.pop()
        pairs = node.value if isinstance(node, yaml.MappingNode) else []
        kids = [n for pair in pairs for n in pair] or (node.value if isinstance(node, yaml.SequenceNode) else [])
        if leaving:
            entered.discard(id(node))
            below = [done[id(k)] for k in kids]
            done[id(node)] = size, height = 1 + sum(b[0] for b in below), 1 + max((b[1] for b in below), default=0)
            _refuse_over(where, (size, MAX_NODES, _EXPANDED), (height, MAX_DEPTH, "levels of nesting"))
        elif id(node) in entered:
            raise ConfigError([f"{where} line {node.start_mark.line + 1}: an alias (*name) inside the node "
                               "it names; recursive structures are not allowed"])
        elif id(node) not in done:
            entered.add(id(node))
            stack += [(node, path, True)] + ([] if pairs else [(k, (path, i), False) for i, k in enumerate(kids)])
            first: dict[Any, yaml.Node] = {}
            for k, v in pairs:
                scalar = isinstance(k, yaml.ScalarNode) and k.tag != "tag:yaml.org,2002:merge"
                stack += [(k, path, False), (v, (path, k.value[:40]) if scalar else path, False)]
                seen = first.setdefault(loader.construct_object(k), k) if scalar else k  # equal as dict keys
                if seen is not k:
                    dups.append((k, seen, path))
    if dups:
        raise ConfigError([f"{where} line {k.start_mark.line + 1}: duplicate key {_short(k.value)} ("
                           + (f"in {_dotted(path)}; " if path else "") + f"first at line {seen.start_mark.line + 1})"
                           "; give each key once" for k, seen, path in dups[:MAX_PROBLEMS + 1]],
                          more=max(0, len(dups) - MAX_PROBLEMS - 1))
    return root


def _dotted(path: Any) -> str:
    """``follower.kp`` from the (parent, part) links of :func:`_check_graph`."""
    return "" if path is None else ".".join(filter(None, (_dotted(path[0]), str(path[1]))))


def read_yaml_file(path: Path, what: str) -> Any:
    """The content of a YAML file, or a :class:`ConfigError` naming ``what`` (config, sweep) and
    the file: missing, a directory, not a regular file, unreadable, over MAX_FILE_BYTES (never
    read further), not UTF-8 text, not valid YAML, or refused by :func:`load_yaml`."""
    name = f"{what}: '{path}'"
    try:
        mode = path.stat().st_mode
        if not stat.S_ISREG(mode):
            raise ConfigError([f"{name} is a directory, not a YAML file" if stat.S_ISDIR(mode) else
                               f"{name} is not a regular file (a device, pipe or socket); give a YAML file"])
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except (FileNotFoundError, NotADirectoryError):
        raise ConfigError([f"{what}: file '{path}' does not exist"]) from None
    except OSError as exc:
        raise ConfigError([f"{name} is unreadable ({exc.strerror or exc})"]) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError([f"{name} is over {MAX_FILE_BYTES >> 20} MB; at most {MAX_FILE_BYTES >> 20} MB is allowed"])
    try:
        if b"\0" in raw:  # valid UTF-8, but no text file holds one
            raise UnicodeDecodeError("utf-8", raw, raw.index(b"\0"), raw.index(b"\0") + 1, "NUL")
        return load_yaml(raw.decode("utf-8"), name)
    except UnicodeDecodeError as exc:
        raise ConfigError([f"{name} is not a text file (byte {exc.start} is not UTF-8 text); "
                           "give a YAML file"]) from None
    except yaml.YAMLError as exc:
        raise ConfigError([f"{name} is not valid YAML ({yaml_reason(exc)})"]) from None


def yaml_reason(exc: yaml.YAMLError) -> str:
    """What is wrong with invalid YAML, and where: ``expected ',' at line 2, column 5``."""
    mark = getattr(exc, "problem_mark", None)
    what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{what} at line {mark.line + 1}, column {mark.column + 1}" if mark else what
