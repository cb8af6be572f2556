"""The documentation's reference pages, generated from the code: block types, the Python API, the CLI.

- blocks: every block type the registry knows (its module's docstring-first line, the class's
  docstring), with its input and output ports (shape, unit, doc), parameters (kind, default,
  bounds or choices, doc) and declared state;
- api: the names `import plateflow` offers, with their signatures and docstrings;
- cli: every `plateflow` command's help, from the parser itself.

docs/hooks.py adds them to the MkDocs site at build time; `python -m plateflow.runners.reference
DIR` writes them as files.
"""

from __future__ import annotations

import argparse
import inspect
import sys
from pathlib import Path


def _cell(v) -> str:
    return str(v).replace("|", "\\|").replace("\n", " ")


def _unit(u) -> str:
    """A port's unit as the table prints it: one per element where it has several (m, m, m/s, m/s)."""
    return _cell(", ".join(u) if isinstance(u, (list, tuple)) else u)


def blocks_page() -> str:
    from plateflow.registry import all_types, origin

    found, problems = all_types()
    out = ["# Block types", "", "Every block type the registry resolves, with its ports, parameters and state "
           "(generated from the block classes; units per element where a port has several).", ""]
    for name in sorted(found):
        cls = found[name]
        doc = inspect.cleandoc(cls.__doc__ or "").strip()
        out += [f"## `{name}`", "", f"`{cls.__module__}.{cls.__qualname__}` ({origin(name)})", "", doc, ""]
        for title, ports in (("Inputs", cls.inputs), ("Outputs", cls.outputs)):
            if ports:
                out += [f"**{title}**", "", "| port | shape | unit | |", "|---|---|---|---|"]
                out += [f"| `{p.name}` | {_cell(list(p.shape)) if not isinstance(p.shape, str) else _cell(p.shape)} | "
                        f"{_unit(p.unit)} | {_cell(p.doc)} |" for p in ports]
                out.append("")
        if cls.params:
            out += ["**Parameters**", "", "| name | kind | default | allowed | |", "|---|---|---|---|---|"]
            for p in cls.params:
                allowed = ", ".join(p.choices) if p.choices else " ".join(
                    x for x in ((f">{'' if p.open_lo else '='} {p.lo:g}" if p.lo is not None else ""),
                                (f"<= {p.hi:g}" if p.hi is not None else "")) if x)
                out.append(f"| `{p.name}` | {p.kind} | `{_cell(p.default)}` | {_cell(allowed)} | {_cell(p.doc)} |")
            out.append("")
        if cls.state:
            out += ["**State**: " + ", ".join(f"`{s.name}` ({_unit(s.unit)})" for s in cls.state), ""]
    if problems:
        out += ["## Types that did not load", ""] + [f"- {_cell(p)}" for p in problems] + [""]
    return "\n".join(out)


def api_page() -> str:
    import plateflow

    out = ["# Python API", "", inspect.cleandoc(plateflow.__doc__ or ""), ""]
    for name in plateflow._PUBLIC:
        obj = getattr(plateflow, name)
        try:
            sig = str(inspect.signature(obj))
        except (TypeError, ValueError):
            sig = ""
        out += [f"## `plateflow.{name}{sig if inspect.isfunction(obj) else ''}`", "", inspect.cleandoc(obj.__doc__ or ""), ""]
        if inspect.isclass(obj):
            for m, f in inspect.getmembers(obj, inspect.isfunction):
                if not m.startswith("_") and f.__qualname__.startswith(obj.__name__ + ".") and f.__doc__:
                    out += [f"### `{name}.{m}{inspect.signature(f)}`", "", inspect.cleandoc(f.__doc__), ""]
    return "\n".join(out)


def cli_page() -> str:
    from plateflow.runners.cli import parser

    ap = parser()
    out = ["# Command line", "", "Every `plateflow` command's help, as `plateflow COMMAND --help` prints it.", "",
           "```text", ap.format_help().rstrip(), "```", ""]
    subs = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subs.choices.items():
        out += [f"## `plateflow {name}`", "", "```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(out)


PAGES = {"blocks.md": blocks_page, "api.md": api_page, "cli.md": cli_page}


if __name__ == "__main__":
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/reference")
    folder.mkdir(parents=True, exist_ok=True)
    for name, page in PAGES.items():
        (folder / name).write_text(page())
