"""What every command shares: the usage error, the overrides (--set, --set-file) and the checks of
numbers and paths given on the command line."""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from plateflow.graph import Graph


UNTIL_STOPPED = 10**12  # ticks: a wall-clock run without --duration goes on until Ctrl-C or SIGTERM

DEFAULT_SIM_S = 10.0  # s: a simulated run without --duration (or a replay) runs this long

class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""

def speed_text(sim_s: float, wall_s: float) -> str:
    """How much faster than real time, to two significant figures: 212x, 3.4x, 0.4x."""
    return f"{sim_s / wall_s:.2g}x" if sim_s / wall_s < 100 else f"{sim_s / wall_s:.0f}x"

def change_text(before: float, after: float) -> str:
    """' (-27.5 %)': after's change relative to before (negative: lower); '' when before is 0."""
    return f" ({100 * (after - before) / abs(before):+.1f} %)" if before != 0 else ""

def _overrides(sets: list[str]) -> dict:
    from plateflow.loader import parse_override

    out = {}
    for text in sets or ():
        try:
            name, value = parse_override(text)
        except ValueError as e:
            raise UsageError(str(e)) from None
        out[name] = value
    return out

def _set_file(path: str) -> list[str]:
    """NAME=VALUE texts from a YAML mapping of overrides."""
    import yaml

    doc = set_file_mapping(path)
    return [f"{k}={yaml.safe_dump(v, default_flow_style=True).strip().removesuffix('...').strip()}" for k, v in doc.items()]


def set_file_mapping(path: str) -> dict:
    """The overrides of a YAML mapping NAME: VALUE (as tune and identify write), checked."""
    import yaml

    try:
        doc = yaml.safe_load(open(path))
    except OSError as e:
        raise UsageError(f"--set-file {path}: cannot read: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        raise UsageError(f"--set-file {path}: not YAML: {e}") from None
    if not isinstance(doc, dict) or not all(isinstance(k, str) for k in doc):
        raise UsageError(f"--set-file {path}: expected a mapping of parameter names to values")
    return doc

def _jsonable(v):
    import numpy as np

    if isinstance(v, np.ndarray):
        return v.tolist()
    return v

def _number(value, flag: str, what: str, positive: bool = True):
    """A command-line number that must be finite (and positive): UsageError naming the flag otherwise."""

    if value is not None and not (math.isfinite(value) and (value > 0 or not positive)):
        raise UsageError(f"{flag} {value:g}: expected a positive, finite {what}")
    return value

def _writable(path, flag: str) -> None:
    """Fail before a run, not after it, on an output file that cannot be written."""

    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise UsageError(f"{flag} {path}: cannot write there (No such file or directory: {folder})")
    if os.path.isdir(path) or not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise UsageError(f"{flag} {path}: cannot write there (permission denied, or a folder)")
    existed = os.path.lexists(path)
    try:  # the access bits do not tell everything (root, /proc, a read-only mount): open it
        with open(path, "ab"):
            pass
    except OSError as e:
        raise UsageError(f"{flag} {path}: cannot write there ({e.strerror})") from None
    if not existed:
        os.remove(path)

def write_whole(path, text: str) -> None:
    """Write `text` to `path` under a temporary name beside it, then rename it into place: a
    command killed while writing leaves the file it had before (or none), never a part of one."""
    part = f"{path}.{os.getpid()}.part"
    try:
        with open(part, "w") as f:
            f.write(text)
        os.replace(part, path)
    finally:
        if os.path.exists(part):
            os.remove(part)


def _every(graph: Graph, hz: float | None, what: str) -> int:
    if hz is None:
        return 1
    every = max(1, round(graph.rate / hz))
    if hz <= 0 or abs(graph.rate / every - hz) > 1e-9 * hz:
        raise UsageError(f"{what} {hz:g} Hz: expected a rate that divides the base rate {graph.rate:g} Hz")
    return every
