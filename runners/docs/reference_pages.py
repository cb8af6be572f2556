"""The documentation's reference pages, generated from the code: block types, the Python API, the CLI.

- blocks: every built-in block type (the class's docstring), with its input and output ports
  (shape, unit, doc; those a setting adds, with it), parameters (kind, default, bounds or
  choices, doc) and declared state, grouped as Simulink's browser groups them;
- api: the names `import plateflow` offers, with their signatures and docstrings;
- cli: every `plateflow` command's help, from the parser itself, at CLI_COLUMNS columns.

They are kept in the repository as docs/reference/*.md, so that they read on GitHub as on the
site: `python -m plateflow.runners.docs.reference_pages` writes them there; docs/hooks.py fails the site's
build when one is not what the code gives (`stale()`), and a test does too.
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


# The library grouped as Simulink's browser groups it; a type in no group (a plugin's) goes last
GROUPS = (
    ("Continuous (discretised at the block's rate) and discrete linear systems",
     ("transfer_function", "lti", "biquad", "notch", "lead_lag", "lowpass", "integrator", "discrete_derivative", "delay")),
    ("Discontinuities", ("saturation", "clip", "deadband", "rate_limiter")),
    ("Math operations and signal routing", ("gain", "sum", "tracking_error", "wiring", "sample_hold")),
    ("Control and kinematics", ("pid", "rotation_residual", "kinematics", "wrist_ik", "plate_pose_ik", "ball_estimator")),
    ("Sources", ("reference",)),
    ("Sinks", ("stop",)),
    ("The rig's plant and sensors (simulation)", ("arm_firmware", "plate_motion", "ball_on_plate", "camera")),
    ("ROS 2 and the robot", ("safety_gate", "ros2_joint_states", "ros2_joint_command", "ros2_robot_status", "ros2_ball",
                             "ros2_ball_state", "ros2_joint_states_pub", "ros2_joint_command_source",
                             "ros2_robot_status_pub", "ros2_ball_pub")),
)


def blocks_page() -> str:
    from plateflow.blocks import BUILTIN
    from plateflow.registry import block_class, origin

    found, problems = {}, []
    for name in sorted(BUILTIN):  # what ships: not the plugins a machine happens to have installed
        try:
            found[name] = block_class(name)
        except Exception as e:
            problems.append(f"{name}: {e}")
    grouped = [(title, [t for t in types if t in found]) for title, types in GROUPS]
    placed = {t for _, types in grouped for t in types}
    grouped.append(("Other built-in types", sorted(set(found) - placed)))
    grouped = [(title, types) for title, types in grouped if types]
    out = ["# Block types", "", "Every built-in block type, with its ports, parameters and state (generated from "
           "the block classes by `python -m plateflow.runners.docs.reference_pages`; units per element where a port has "
           "several), grouped as Simulink's library browser groups them. A plugin's types are its own package's "
           "to document.", ""]
    out += [f"- **{title}**: " + ", ".join(f"[`{t}`](#{t})" for t in types) for title, types in grouped] + [""]
    for title, types in grouped:
        out += [f"## {title}", ""]
        for name in types:
            out += _block_section(name, found[name], origin(name))
    if problems:
        out += ["## Types that did not load", ""] + [f"- {_cell(p)}" for p in problems] + [""]
    return "\n".join(out)


SAMPLE_DT = 0.002  # s: the period the reference builds each block type at, to read its ports


def _ports(cls) -> dict[str, list]:
    """{"Inputs"/"Outputs": [(port, the setting it needs or "")]}: the ports of a block built with
    its defaults, then those that a bool parameter set true or another choice of a parameter adds
    (a block's setup decides some: the estimator's qdot and J_r with tilt_rate: true)."""
    def built(**params):
        try:
            return cls("reference", SAMPLE_DT, **params)
        except Exception:  # a type that cannot be built so: its class's declared ports
            return None

    base = built() or cls
    out = {"Inputs": [(p, "") for p in base.inputs], "Outputs": [(p, "") for p in base.outputs]}
    for param in cls.params:
        values = [True] if param.kind == "bool" and not param.default else \
            [c for c in (param.choices or ()) if c != param.default]
        for v in values:
            other = built(**{param.name: v})
            if other is None:
                continue
            for title, ports in (("Inputs", other.inputs), ("Outputs", other.outputs)):
                have = {p.name for p, _ in out[title]}
                out[title] += [(p, f"with `{param.name}: {str(v).lower() if isinstance(v, bool) else v}`")
                               for p in ports if p.name not in have]
    return out


def _default(value):
    """A parameter's default as the page prints it: a file shipped with plateflow by its place in
    the package (blocks/models/ur7e.urdf), not by the path it has on the machine that wrote the page."""
    import os

    import plateflow.blocks

    if isinstance(value, str) and os.path.isabs(value):
        package = Path(plateflow.blocks.__file__).resolve().parent
        try:
            return f"blocks/{Path(value).resolve().relative_to(package).as_posix()} (shipped)"
        except ValueError:
            return value
    return value


def _block_section(name: str, cls, where: str) -> list[str]:
    """One block type's section: its docstring, ports, parameters and state."""
    out = []
    doc = inspect.cleandoc(cls.__doc__ or "").strip()
    out += [f"### `{name}`", "", f"`{cls.__module__}.{cls.__qualname__}` ({where})", "", doc, ""]
    for title, ports in _ports(cls).items():
        if ports:
            out += [f"**{title}**", "", "| port | shape | unit | |", "|---|---|---|---|"]
            out += [f"| `{p.name}` | {_cell(list(p.shape)) if not isinstance(p.shape, str) else _cell(p.shape)} | "
                    f"{_unit(p.unit)} | {_cell(p.doc)}{' (' + when + ')' if when else ''} |" for p, when in ports]
            out.append("")
    if cls.params:
        out += ["**Parameters**", "", "| name | kind | default | allowed | |", "|---|---|---|---|---|"]
        for p in cls.params:
            allowed = ", ".join(p.choices) if p.choices else " ".join(
                x for x in ((f">{'' if p.open_lo else '='} {p.lo:g}" if p.lo is not None else ""),
                            (f"<= {p.hi:g}" if p.hi is not None else "")) if x)
            out.append(f"| `{p.name}` | {p.kind} | `{_cell(_default(p.default))}` | {_cell(allowed)} | {_cell(p.doc)} |")
        out.append("")
    if cls.state:
        out += ["**State**: " + ", ".join(f"`{s.name}` ({_unit(s.unit)})" for s in cls.state), ""]
    return out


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


CLI_COLUMNS = 100  # the help's width, whatever the terminal that builds the docs


def cli_page() -> str:
    import os

    from plateflow.runners.cli import parser

    was = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(CLI_COLUMNS)  # argparse wraps at the terminal's width
    try:
        return _cli_page(parser())
    finally:
        if was is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = was


def _cli_page(ap) -> str:
    out = ["# Command line", "", "Every `plateflow` command's help, as `plateflow COMMAND --help` prints it.", "",
           "```text", ap.format_help().rstrip(), "```", ""]
    subs = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subs.choices.items():
        out += [f"## `plateflow {name}`", "", "```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(out)


PAGES = {"blocks.md": blocks_page, "api.md": api_page, "cli.md": cli_page}
FOLDER = Path(__file__).resolve().parents[2] / "docs" / "reference"  # in a clone: the repository's docs/


def stale(folder: Path = FOLDER) -> list[str]:
    """The pages in folder that are not what the code gives now (missing ones too)."""
    return [name for name, page in PAGES.items()
            if not (folder / name).exists() or (folder / name).read_text() != page()]


if __name__ == "__main__":
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    for name, page in PAGES.items():
        (folder / name).write_text(page())
        print(f"{folder / name}")
