"""The architecture as a contract over the import graph of ``sim`` and ``policies``.

Every import counts, also those inside functions (a lazy import is still a dependency). Each module
belongs to the first layer whose prefix it matches; a layer may import only what its row allows. The
rows are the layering the README's "Layout" section describes: kernels at the bottom, then the orbit
catalog, the estimators and the policies, then configuration, the loop, the records, the paper's
analyses, the composition root, campaigns, and the command line on top.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "policies")

# (layer prefix, prefixes it may import besides itself). Order: first match wins.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("sim.blas", ()),
    ("sim.errors", ()),
    ("sim.kernels", ()),
    ("sim.orbits", ("sim.kernels", "sim.errors")),
    ("sim.estimation", ("sim.kernels", "sim.errors")),
    ("policies", ("sim.errors",)),
    ("sim.config", ("sim.kernels", "sim.errors")),
    ("sim.loop", ("sim.kernels", "sim.orbits", "sim.estimation", "policies", "sim.errors")),
    ("sim.records", ("sim.kernels", "sim.orbits", "sim.estimation", "sim.config", "sim.loop.result",
                     "sim.loop.world", "sim.blas", "sim.errors")),
    ("sim.paper", ("sim.kernels", "sim.orbits", "policies", "sim.config", "sim.records", "sim.errors")),
    ("sim.api", ("sim.kernels", "sim.orbits", "sim.estimation", "policies", "sim.config", "sim.loop",
                 "sim.records", "sim.errors")),
    ("sim.campaign", ("sim.kernels", "sim.config", "sim.records", "sim.api", "sim.errors")),
    ("sim.commands", ("sim",  "policies")),
    ("sim.cli", ("sim.commands", "sim.errors")),
    ("sim", ()),  # the package's own __init__
)


def module_sources(root: Path = ROOT) -> dict[str, str]:
    """Dotted module name -> source text, for every module of our packages."""
    out: dict[str, str] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path.read_text()
    return out


def imports_of(name: str, source: str, known: Iterable[str]) -> set[str]:
    """Our modules that ``name`` imports (``from a import b`` counts ``a.b`` when that is a module)."""
    known = set(known)
    found: set[str] = set()
    package = name if f"{name}.__init__" in known else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def layer_of(module: str) -> tuple[str, tuple[str, ...]]:
    for prefix, allowed in LAYERS:
        if module == prefix or module.startswith(prefix + "."):
            return prefix, allowed
    raise AssertionError(f"{module}: in no layer; add it to LAYERS")


def _within(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def violations(sources: Mapping[str, str]) -> list[str]:
    """Every import that its layer does not allow, as ``importer -> imported``."""
    bad = []
    for name, source in sources.items():
        prefix, allowed = layer_of(name)
        for target in sorted(imports_of(name, source, sources)):
            if _within(target, prefix) or any(_within(target, a) for a in allowed):
                continue
            bad.append(f"{name} -> {target}")
    return bad


def cycles(sources: Mapping[str, str]) -> list[list[str]]:
    """The import cycles (strongly connected components of more than one module)."""
    graph = {name: imports_of(name, src, sources) for name, src in sources.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


# Package __init__ modules import their children; a child importing its package is not a cycle of
# the architecture, so cycles are checked without the package nodes.
def _without_packages(sources: Mapping[str, str]) -> dict[str, str]:
    names = set(sources)
    return {n: s for n, s in sources.items() if not any(o.startswith(n + ".") for o in names)}


def test_every_import_follows_the_layers() -> None:
    assert violations(module_sources()) == []


def test_no_import_cycles() -> None:
    assert cycles(_without_packages(module_sources())) == []


def test_nothing_imports_the_command_line() -> None:
    sources = module_sources()
    users = [f"{n} -> {t}" for n, s in sources.items() if not _within(n, "sim.commands") and n != "sim.cli"
             for t in imports_of(n, s, sources) if _within(t, "sim.commands") or t == "sim.cli"]
    assert users == []


@pytest.mark.parametrize(
    ("module", "upward"),
    [
        ("sim.kernels.dynamics", "from sim.config.schema import RunConfig"),
        ("sim.kernels.measurement", "import sim.loop.closed_loop"),
        ("policies.myopic", "from sim.kernels import propagate"),
        ("sim.config.schema", "from policies.base import policy_ids"),
        ("sim.records.metrics", "from sim.loop.closed_loop import run_loop"),
        ("sim.estimation.ekf", "from sim.api import run"),
    ],
)
def test_the_contract_fails_on_an_upward_import(module: str, upward: str) -> None:
    sources = module_sources()
    sources[module] = sources[module] + f"\n\ndef _added():\n    {upward}\n"
    assert violations(sources), f"{module}: '{upward}' was not caught"


def test_the_cycle_check_finds_a_cycle() -> None:
    sources = _without_packages(module_sources())
    sources["sim.kernels.constants"] += "\nimport sim.kernels.dynamics\n"
    assert any("sim.kernels.constants" in c for c in cycles(sources))
