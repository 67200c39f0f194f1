"""Imports point one way: the package's layering, read from every module's own imports.

The rule table below is the intended layering (docs/architecture.md explains it). Every
``import`` counts, at module level or inside a function: a lazy import is still a
dependency, and a circle of lazy imports is still a circle.
"""

from __future__ import annotations

import ast
import shutil
from dataclasses import dataclass
from pathlib import Path

import networkx as nx

PACKAGE = "daaam_cli"
PACKAGE_DIR = Path(__file__).resolve().parent.parent / PACKAGE

STAGES = ("ingest", "mapping", "describe", "optimize", "cluster", "export", "query", "evaluate", "sim")
CLI = ("cli", "__main__")
RUNNERS = ("batch", "realtime")

# layer (top-level name under daaam_cli/) → (what it may import: None = anything not forbidden,
# what it must not import). Names are top-level modules or packages of daaam_cli.
RULES: dict[str, tuple[tuple[str, ...] | None, tuple[str, ...]]] = {
    "core": (("core", "errors"), ()),
    "artifacts": (None, STAGES + ("models",) + CLI + RUNNERS),
    "sources": (None, STAGES + ("models",) + CLI + RUNNERS),
    "models": (None, STAGES + CLI + RUNNERS),
    **{stage: (None, CLI + RUNNERS + ("serve", "sweep")) for stage in STAGES},
    # the memory as a service: the query layer's tools over a loaded graph, below the CLI
    "serve": (None, CLI + RUNNERS + tuple(s for s in STAGES if s != "query")),
    # sweeps call the CLI as processes (make, Ray); they never import it, a runner or a stage's algorithms
    "sweep": (None, CLI + RUNNERS + ("serve", "ingest", "mapping", "describe", "optimize", "cluster", "export",
                                     "query", "evaluate")),
}


@dataclass(frozen=True)
class Import:
    source: str  # importing module, dotted
    target: str  # imported module of the package, dotted
    path: Path
    line: int


def _modules(root: Path) -> dict[str, Path]:
    mods = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def _imports(root: Path) -> tuple[dict[str, Path], list[Import]]:
    """Every import of a package module by a package module (the nearest existing module)."""
    mods = _modules(root)
    found: list[Import] = []
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in mods else module for a in node.names]
            for target in targets:
                if target != PACKAGE and not target.startswith(PACKAGE + "."):
                    continue
                while target not in mods and "." in target:
                    target = target.rsplit(".", 1)[0]
                if target != name:
                    found.append(Import(name, target, path, node.lineno))
    return mods, found


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def layering_violations(root: Path = PACKAGE_DIR) -> list[str]:
    """One line per broken rule: the file, the line, the import and the rule it breaks."""
    mods, imports = _imports(root)
    problems = []
    for imp in imports:
        src, dst = _layer(imp.source), _layer(imp.target)
        if src not in RULES or src == dst or dst == PACKAGE:
            continue
        allowed, forbidden = RULES[src]
        where = f"{imp.path.relative_to(root.parent)}:{imp.line}"
        if (allowed is not None and dst not in allowed) or dst in forbidden:
            rule = f"{src}/ may import only {', '.join(allowed)}" if allowed is not None else (
                f"{src}/ must not import {', '.join(forbidden)}")
            problems.append(f"{where}: imports {imp.target} ({rule})")
    graph = nx.DiGraph()
    graph.add_nodes_from(mods)
    first: dict[tuple[str, str], Import] = {}
    for imp in imports:
        graph.add_edge(imp.source, imp.target)
        first.setdefault((imp.source, imp.target), imp)
    for component in nx.strongly_connected_components(graph):
        if len(component) < 2:
            continue
        cycle = [a for a, _ in nx.find_cycle(graph.subgraph(component))]
        steps = []
        for a, b in zip(cycle, cycle[1:] + cycle[:1], strict=True):
            imp = first[(a, b)]
            steps.append(f"{imp.path.relative_to(root.parent)}:{imp.line} imports {b}")
        problems.append(f"import cycle {' → '.join(cycle + cycle[:1])}: " + "; ".join(steps))
    return sorted(problems)


def test_the_package_keeps_its_layering():
    problems = layering_violations()
    assert not problems, "imports break the layering (docs/architecture.md):\n" + "\n".join(problems)


def test_every_layer_named_in_the_rules_exists():
    layers = {_layer(m) for m in _modules(PACKAGE_DIR)}
    for name, (allowed, forbidden) in RULES.items():
        assert name in layers, f"rule for '{name}', which is not a part of {PACKAGE}"
        for other in (allowed or ()) + forbidden:
            assert other in layers, f"rule for '{name}' names '{other}', which is not a part of {PACKAGE}"


def _copy(tmp_path: Path) -> Path:
    root = tmp_path / PACKAGE
    shutil.copytree(PACKAGE_DIR, root, ignore=shutil.ignore_patterns("__pycache__"))
    return root


def test_a_broken_rule_is_named(tmp_path):
    root = _copy(tmp_path)
    before = set(layering_violations(root))
    (root / "core" / "leaky.py").write_text(
        '"""A core module that reaches up."""\n\nfrom daaam_cli.mapping.track import Tracker\n')
    (root / "models" / "reach.py").write_text(
        "def f():\n    from daaam_cli.cli import main\n    return main\n")
    (root / "sources" / "uses_stage.py").write_text("from ..ingest import stage\n")
    problems = [p for p in layering_violations(root) if p not in before]
    assert problems == [
        "daaam_cli/core/leaky.py:3: imports daaam_cli.mapping.track (core/ may import only core, errors)",
        "daaam_cli/models/reach.py:2: imports daaam_cli.cli.main (models/ must not import "
        + ", ".join(("ingest", "mapping", "describe", "optimize", "cluster", "export", "query", "evaluate", "sim",
                     "cli", "__main__", "batch", "realtime")) + ")",
        "daaam_cli/sources/uses_stage.py:1: imports daaam_cli.ingest.stage (sources/ must not import "
        + ", ".join(STAGES + ("models",) + CLI + RUNNERS) + ")",
    ]


def test_an_import_cycle_is_named(tmp_path):
    root = _copy(tmp_path)
    before = set(layering_violations(root))
    (root / "core" / "ping.py").write_text("from daaam_cli.core import pong\n")
    (root / "core" / "pong.py").write_text("def f():\n    import daaam_cli.core.ping\n")
    problems = [p for p in layering_violations(root) if p not in before]
    assert len(problems) == 1
    assert problems[0].startswith("import cycle daaam_cli.core.p")
    assert "daaam_cli/core/ping.py:1 imports daaam_cli.core.pong" in problems[0]
    assert "daaam_cli/core/pong.py:2 imports daaam_cli.core.ping" in problems[0]
