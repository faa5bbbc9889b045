"""The package's layers point one way: no module imports a module of a higher layer, and the
import graph between cfmpc modules has no cycle (lazy imports inside functions included)."""

from __future__ import annotations

import ast
from pathlib import Path

import cfmpc

#: Layers, lowest first: a module may import its own layer and the ones below it.
LAYERS: tuple[frozenset[str], ...] = tuple(frozenset(layer) for layer in (
    {"errors", "interfaces", "progress", "resources", "configlib", "lie", "__init__"},
    {"robot"},
    {"kinematics", "rigid_body"},
    {"gait"},
    {"ocp"},
    {"solver"},
    {"config", "terrain"},
    {"controller"},
    {"sim"},
    {"viz"},
    {"experiments"},
    {"cli", "__main__"},
))  # fmt: skip

ROOT = Path(cfmpc.__file__).parent


def _layer(top: str) -> int:
    for i, layer in enumerate(LAYERS):
        if top in layer:
            return i
    raise AssertionError(f"cfmpc.{top} is in no layer: add it to LAYERS")


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = [p for p in rel.parts if p != "__init__"] or ["__init__"]
        out[".".join(["cfmpc", *parts])] = path
    return out


def _imports(path: Path, module: str) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    found = set()
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "cfmpc"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.split(".")[0] == "cfmpc":
                found.add(name)
                found |= {f"{name}.{a.name}" for a in node.names}
    return found


def _top(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_no_module_imports_a_higher_layer():
    modules = _modules()
    bad = []
    for mod, path in modules.items():
        here = _layer(_top(mod))
        for target in _imports(path, mod):
            t = target
            while t not in modules and "." in t:  # "from x import name": x is the module
                t = t.rsplit(".", 1)[0]
            if t not in modules:
                continue
            if _layer(_top(t)) > here:
                bad.append(f"{mod} (layer {here}) imports {t} (layer {_layer(_top(t))})")
    assert not bad, "upward imports:\n" + "\n".join(sorted(set(bad)))


def test_no_import_cycle_between_packages():
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for mod, path in modules.items():
        src = _top(mod)
        for target in _imports(path, mod):
            dst = _top(target)
            if dst != src and dst != "__init__":
                graph.setdefault(src, set()).add(dst)
    seen, stack = set(), []

    def visit(node: str) -> None:
        if node in stack:
            raise AssertionError("import cycle: " + " -> ".join([*stack, node]))
        if node in seen:
            return
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            visit(nxt)
        stack.pop()
        seen.add(node)

    for node in sorted(graph):
        visit(node)
