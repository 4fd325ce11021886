"""The package's shape: layers that import only downwards, no import cycles, modules one reads in a sitting."""

from __future__ import annotations

import ast

import pytest

from conftest import ROOT

PACKAGE = ROOT / "twoarm_mj"
# each layer may import itself and the layers before it
LAYERS = ["errors", "laws", "model", "loop", "analysis", "io", "sweep", "cli"]


def _modules() -> dict[str, object]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        out[name] = path
    return out


MODULES = _modules()


def _imports(path) -> set[str]:
    """The package modules ``path`` imports anywhere in it (function-level imports included)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("twoarm_mj"):
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in MODULES}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("twoarm_mj")}
    return found & set(MODULES)


GRAPH = {m: _imports(p) - {m} for m, p in MODULES.items()}


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else None


def test_no_module_imports_one_that_imports_it_back():
    seen, done = [], set()

    def visit(m):
        if m in seen:
            cycle = seen[seen.index(m):] + [m]
            pytest.fail(f"import cycle: {' -> '.join(cycle)}")
        if m in done:
            return
        seen.append(m)
        for n in sorted(GRAPH[m]):
            visit(n)
        seen.pop()
        done.add(m)

    for m in sorted(GRAPH):
        visit(m)


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _layer(m) is not None))
def test_a_layer_imports_only_itself_and_the_layers_below(module):
    upward = [n for n in GRAPH[module] if _layer(n) is not None and _layer(n) > _layer(module)]
    assert not upward, f"{module} imports {upward} from a layer above it ({' < '.join(LAYERS)})"


def test_no_module_is_past_what_one_reads_in_a_sitting():
    sources = [p for p in PACKAGE.rglob("*") if p.suffix in (".py", ".c")]
    long = {str(p.relative_to(ROOT)): n for p in sources if (n := len(p.read_text().splitlines())) > 300}
    assert not long, long
