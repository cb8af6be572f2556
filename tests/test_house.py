"""The house rules a reader relies on: imports that name where things are, and no import circle."""

import ast
from pathlib import Path

import networkx as nx
from conftest import ROOT

FOLDERS = {"plateflow": "plateflow", "plateflow.blocks": "blocks", "plateflow.runners": "runners",
           "plateflow.graphs": "graphs", "plateflow.studies": "studies"}


def modules() -> dict[str, Path]:
    out = {}
    for pkg, folder in FOLDERS.items():
        for f in (ROOT / folder).rglob("*.py"):
            rel = f.relative_to(ROOT / folder).with_suffix("")
            parts = pkg.split(".") + [p for p in rel.parts if p != "__init__"]
            out[".".join(parts)] = f
    return out


def imports(name: str, path: Path) -> list[tuple[str, int, int]]:
    """(imported module, relative level, line) of every import in a module, lazy ones included."""
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - (node.level - 1)] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            out.append((target, node.level, node.lineno))
            out += [(f"{target}.{a.name}", node.level, node.lineno) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, 0, node.lineno) for a in node.names]
    return out


def test_no_relative_import_climbs_out_of_its_folder():
    climbing = [f"{path.relative_to(ROOT)}:{line}" for name, path in modules().items()
                for _, level, line in imports(name, path) if level > 1]
    assert climbing == []


def test_no_import_circle_among_plateflows_modules():
    mods = modules()
    g = nx.DiGraph()
    for name, path in mods.items():
        for target, _, _ in imports(name, path):
            if target in mods and target != name and not name.startswith(target + "."):
                g.add_edge(name, target)
    assert list(nx.simple_cycles(g)) == []


def test_no_module_under_runners_is_over_400_lines():
    """One idea per module: the tools' modules stay short enough to read in one sitting."""
    long = {str(p.relative_to(ROOT)): n for p in (ROOT / "runners").rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 400}
    assert long == {}
