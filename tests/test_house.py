"""The house rules a reader relies on: imports that name where things are, and no import circle."""

import ast
import re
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


def test_runners_is_one_folder_per_tool_and_the_layout_page_lists_each():
    """runners/ holds folders and its __init__ only, and docs/layout.md names every folder of it,
    no more and no fewer."""
    runners = ROOT / "runners"
    assert sorted(p.name for p in runners.glob("*.py")) == ["__init__.py"]
    folders = {p.name for p in runners.iterdir() if (p / "__init__.py").is_file()}
    assert set(re.findall(r"`runners/(\w+)/`", (ROOT / "docs" / "layout.md").read_text())) == folders


def test_each_package_docstring_gives_one_line_per_folder():
    """plateflow.runners and plateflow.blocks open with a line per sub-package, `name/  what it is`."""
    import plateflow.blocks
    import plateflow.runners

    for package in (plateflow.runners, plateflow.blocks):
        root = Path(package.__file__).parent
        folders = {p.name for p in root.iterdir() if (p / "__init__.py").is_file()}
        lines = [line.split()[0] for line in package.__doc__.splitlines() if re.match(r"    \w+/ ", line)]
        assert sorted(lines) == sorted(f"{f}/" for f in folders), package.__name__


def test_no_function_of_the_command_line_is_over_60_lines():
    """A command reads as its steps: no function in runners/cli/ is over 60 lines."""
    long = {}
    for path in (ROOT / "runners" / "cli").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > 60:
                long[f"{path.name}:{node.name}"] = node.end_lineno - node.lineno + 1
    assert long == {}
