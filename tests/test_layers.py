"""The package layout keeps its layers: no module imports a layer above it, and no import cycle.

Reads every module under app/ with `ast` (module-level and function-level imports alike, since
a lazy import is still a dependency), then checks each import against the allowed-dependency
table of docs/architecture.md and looks for cycles between modules (among imports that run:
the window's controllers name `MainWindow` under `if TYPE_CHECKING:` only). Also imports every
module, so a cycle that Python would trip over at import time fails here too.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
APP = ROOT / "app"

# Layer of app.core -> the layers it may import (besides itself). docs/architecture.md.
BASE = {"types", "xdg", "untrusted", "text"}
ALLOWED: dict[str, set[str]] = {
    "types": set(),
    "text": set(),
    "xdg": set(),
    "untrusted": set(),
    "processing": BASE,
    "logs": BASE,
    "control": BASE,
    "link": BASE,
    "motion": BASE,
    "input": BASE | {"processing", "logs"},
    "sim": BASE | {"link"},
    "engine": BASE | {"processing", "logs", "control", "link", "motion", "input", "sim"},
}
# Outside the core: widgets never reach the window or the commands that host them.
FRONT_FORBIDDEN: dict[str, set[str]] = {
    "app.widgets": {"app.main_window", "app.commands", "app.cli"},
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def all_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(APP.rglob("*.py"))}


def _type_only_nodes(tree: ast.AST) -> set[ast.AST]:
    """Import nodes under `if TYPE_CHECKING:`: they never run, they only name a type."""
    nodes: set[ast.AST] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                nodes.update(ast.walk(child))
    return nodes


def imports_of(path: Path, name: str, *, type_only: bool = True) -> set[str]:
    """The project modules `path` imports; `type_only=False` leaves out the imports under
    `if TYPE_CHECKING:` (a controller naming its owner's type is no runtime dependency)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    skipped = set() if type_only else _type_only_nodes(tree)
    for node in ast.walk(tree):
        if node in skipped:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            found.add(target)
            # `from app.core.input import devices` imports the module app.core.input.devices
            found.update(f"{target}.{alias.name}" for alias in node.names)
    return {imp for imp in found if imp == "app" or imp.startswith("app.")}


def resolve(imported: str, modules: dict[str, Path]) -> str | None:
    """The project module an import refers to (longest existing prefix), or None."""
    parts = imported.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in modules:
            return candidate
        parts.pop()
    return None


def core_layer(module: str) -> str | None:
    if not module.startswith("app.core."):
        return None
    return module.split(".")[2]


def graph(*, type_only: bool = True) -> dict[str, set[str]]:
    modules = all_modules()
    edges: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets = {resolve(imp, modules) for imp in imports_of(path, name, type_only=type_only)}
        edges[name] = {t for t in targets if t is not None and t != name}
    return edges


def test_no_module_imports_a_layer_above_it() -> None:
    problems = []
    for module, targets in graph().items():
        layer = core_layer(module)
        for target in sorted(targets):
            if layer is not None:
                if target in ("app", "app.core"):  # app.__version__, the core's docstring
                    continue
                target_layer = core_layer(target)
                if target_layer is None:
                    problems.append(f"{module} imports {target}: app/core never imports the GUI")
                elif target_layer != layer and target_layer not in ALLOWED[layer]:
                    problems.append(f"{module} ({layer}) imports {target} ({target_layer})")
            for prefix, forbidden in FRONT_FORBIDDEN.items():
                if module.startswith(prefix) and any(target.startswith(f) for f in forbidden):
                    problems.append(f"{module} imports {target}")
    assert not problems, "layer violations:\n" + "\n".join(problems)


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """A cycle between project modules, as a path, or None (iterative DFS)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    for start in sorted(edges):
        if state.get(start):
            continue
        stack = [(start, iter(sorted(edges[start])))]
        path = [start]
        state[start] = 1
        while stack:
            node, children = stack[-1]
            for child in children:
                # A package importing its own submodules (re-exports) is not a cycle.
                if child.startswith(node + "."):
                    continue
                if state.get(child) == 1:
                    return [*path[path.index(child) :], child]
                if not state.get(child):
                    state[child] = 1
                    stack.append((child, iter(sorted(edges.get(child, ())))))
                    path.append(child)
                    break
            else:
                state[node] = 2
                stack.pop()
                path.pop()
    return None


def test_no_import_cycles() -> None:
    # Layers count type-only imports too (above); a cycle needs imports that run.
    cycle = find_cycle(graph(type_only=False))
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_cycle_finder_finds_a_cycle() -> None:
    # The checker itself must be able to fail.
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_layer_rule_sees_a_violation(tmp_path: Path) -> None:
    path = tmp_path / "mod.py"
    path.write_text("def f():\n    from app.core.engine import CockpitCore\n", encoding="utf-8")
    assert "app.core.engine" in imports_of(path, "app.core.link.mod")
    assert "engine" not in ALLOWED["link"]


@pytest.mark.parametrize("name", sorted(set(all_modules()) - {"app.__main__"}))  # runs the CLI
def test_every_module_imports(name: str) -> None:
    importlib.import_module(name)


def test_only_imports_under_type_checking_are_left_out_of_the_cycle_graph(tmp_path) -> None:
    source = tmp_path / "owner.py"
    source.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from app.main_window import MainWindow\n"
        "def later():\n    from app.settings import GuiSettings\n"
    )
    assert imports_of(source, "app.owner") >= {"app.main_window", "app.settings"}
    runtime = imports_of(source, "app.owner", type_only=False)
    assert "app.settings" in runtime and "app.main_window" not in runtime
