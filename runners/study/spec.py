"""A study file: which graph, which scenarios, which parameters vary and how, how many seeds.

    graph: graphs/sim_closed_loop.yaml
    set: {reference.t_start: 0.0}             # every run (dotted names, as --set)
    scenarios:                                # name: overrides (and duration: s)
      step: {reference.kind: step, duration: 10}
      circle: {reference.kind: circle, reference.amplitude: 0.08, duration: 30}
    vary:                                     # dotted name (or a label with `names:`): a distribution
      latency: {values: [0.02, 0.033, 0.06], names: [camera.latency, estimator.latency]}
      camera.noise: {range: [0.0005, 0.002], count: 4}
      ctl.kp: {uniform: [1.0, 1.6]}           # also normal: [mean, sd], loguniform: [lo, hi], choice: [...]
    sampling: grid                            # grid (values, range, choice), random or lhs (samples: N)
    samples: 20
    seeds: 3                                  # every block with a `seed` parameter gets 0 .. seeds-1
    metrics: [settling_s, overshoot_pct, rms_error_m]     # default: every metric of the run table
    margins: {open_at: [ctl.pid_x.u, ctl.pid_y.u]}   # the linear analysis once per parameter set: the worst
                                              # PM, GM and Ms over the loops opened at each signal
    log: {signals: [X_true, r, q], rate: 100} # each run's MCAP log in OUT/logs/SCENARIO/ (as plateflow run --log)
    scheduler: tcp://host:8786                # an existing Dask cluster (default: a LocalCluster)

A parameter set is a "cell"; its key is the JSON of its values, so that the same file gives the
same cells (random and Latin-hypercube samples are drawn from `seed`, default 0). Limits:
MAX_CELLS parameter sets, MAX_RUNS runs, MAX_SEEDS seeds.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from plateflow import yaml_marks

from .cells import check_against_graph, draw_cells
from .model import DISTRIBUTIONS, KEYS, MAX_CELLS, MAX_RUNS, MAX_SEEDS, METRICS, Scenario, Study, StudyError, Vary


def _fail(path, where: str, message: str, line: int | None = None):
    raise StudyError(f"{path}:{line}: {where}: {message}" if line else f"{path}: {where}: {message}")


def _line(doc, key) -> int | None:
    """The line of `key` in a mapping read by plateflow's YAML loader (None for another mapping)."""
    return doc.line_of(key) if hasattr(doc, "line_of") else None


def _uniform_values(path, where: str, values: list, line) -> list:
    """A values:/choice: list with one type: numbers all as floats (1 and 0.5 alike), or all
    strings, or all booleans; a string among numbers is an error at its line."""
    numeric = [isinstance(v, (int, float)) and not isinstance(v, bool) for v in values]
    if all(numeric):
        return [float(v) for v in values]
    kinds = {type(v).__name__ for v in values}
    if len(kinds) > 1:
        odd = next(v for v, n in zip(values, numeric) if not n) if any(numeric) else values[0]
        _fail(path, where, f"mixed value types ({', '.join(sorted(kinds))}): {odd!r} among them; a parameter's "
                           "values are all numbers, all strings or all booleans", line)
    return list(values)


def _number_list(path, where, x, n=None, line=None) -> list:
    if not isinstance(x, list) or (n is not None and len(x) != n) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in x):
        _fail(path, where, f"expected a list of {n or 'some'} finite numbers, got {x!r}", line)
    return [float(v) for v in x]


def _vary(path, label: str, spec, line) -> Vary:
    where = f"vary.{label}"
    if not isinstance(spec, dict):
        _fail(path, where, f"expected a mapping such as {{values: [1, 2]}}, got {spec!r}", line)
    names = spec.get("names", [label])
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        _fail(path, f"{where}.names", f"expected a list of dotted parameter names, got {names!r}", _line(spec, "names"))
    kinds = [k for k in spec if k in DISTRIBUTIONS]
    unknown = [k for k in spec if k not in DISTRIBUTIONS and k not in ("names", "count")]
    if unknown or len(kinds) != 1:
        _fail(path, where, f"expected one of {', '.join(DISTRIBUTIONS)} (and names:, count: for a range), got "
                           f"{', '.join(map(str, spec))}", line)
    kind = kinds[0]
    arg = spec[kind]
    at = _line(spec, kind) or line
    if kind in ("values", "choice"):
        if not isinstance(arg, list) or not arg or len(arg) > MAX_CELLS:
            _fail(path, f"{where}.{kind}", f"expected a non-empty list, got {arg!r}", at)
        args = _uniform_values(path, f"{where}.{kind}", arg, at)
    elif kind == "range":
        count = spec.get("count")
        if not isinstance(count, int) or isinstance(count, bool) or not 2 <= count <= MAX_CELLS:
            _fail(path, f"{where}.count", f"a range needs a count of 2 to {MAX_CELLS}, got {count!r}",
                  _line(spec, "count") or line)
        lo, hi = _number_list(path, f"{where}.range", arg, 2, at)
        if not lo < hi:
            _fail(path, f"{where}.range", f"expected [low, high] with low < high, got {arg!r}", at)
        args = [[lo, hi], count]
    else:
        a, b = _number_list(path, f"{where}.{kind}", arg, 2, at)
        if kind == "normal" and b <= 0:
            _fail(path, f"{where}.normal", f"the standard deviation must be positive, got {b:g}", at)
        if kind in ("uniform", "loguniform") and not a < b:
            _fail(path, f"{where}.{kind}", f"expected [low, high] with low < high, got {arg!r}", at)
        if kind == "loguniform" and a <= 0:
            _fail(path, f"{where}.loguniform", f"the bounds must be positive, got {arg!r}", at)
        args = [a, b]
    return Vary(label, names, kind, args)


IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _custom_metrics(path: Path, spec, line) -> dict | None:
    """`custom_metrics: FILE.py:FUNCTION` (the file relative to the study file): its source and
    function, checked to import and to be a function here before any run."""
    if spec is None:
        return None
    if not isinstance(spec, str) or ":" not in spec or not spec.rsplit(":", 1)[0].endswith(".py"):
        _fail(path, "custom_metrics", f"expected FILE.py:FUNCTION, got {spec!r}", line)
    file, function = spec.rsplit(":", 1)
    source = (path.parent / file).resolve()
    try:
        text = source.read_text()
    except OSError as e:
        _fail(path, "custom_metrics", f"cannot read {source}: {e.strerror or e}", line)
    import importlib.util

    mod_spec = importlib.util.spec_from_file_location("plateflow_metrics_check", source)
    module = importlib.util.module_from_spec(mod_spec)
    try:
        mod_spec.loader.exec_module(module)
    except Exception as e:  # the user's module fails to import: say so, where
        _fail(path, "custom_metrics", f"{source} does not import: {type(e).__name__}: {e}", line)
    if not callable(getattr(module, function, None)):
        _fail(path, "custom_metrics", f"{source} has no function {function}", line)
    return {"file": str(source), "function": function, "text": text}


def load_study(path, check: bool = True, set_file: dict | None = None) -> Study:
    """Parse and check a study file, draw its cells and (`check`) load the graph with every
    cell's overrides (check_against_graph); StudyError on anything wrong. `set_file` (the
    command's --set-file) overrides the file's set: (the scenarios' and the cells' own values
    still go on top)."""
    from plateflow.loader import shipped

    path = shipped(path)
    doc = yaml_marks.load_file(path, StudyError)
    if not isinstance(doc, dict):
        _fail(path, "top level", "expected a mapping with graph:, scenarios:, vary:", 1)
    unknown = sorted(set(doc) - KEYS)
    if unknown:
        _fail(path, unknown[0], f"unknown key (known: {', '.join(sorted(KEYS))})", _line(doc, unknown[0]))
    graph = doc.get("graph")
    if not isinstance(graph, str):
        _fail(path, "graph", "expected the graph file to study", _line(doc, "graph"))
    g = Path(graph)
    graph_path = g if g.is_absolute() else (path.parent / g if (path.parent / g).exists() else shipped(graph))
    if Path(graph_path).exists():  # absolute: a task names it for a worker in another folder
        graph_path = Path(graph_path).resolve()
    base = doc.get("set") or {}
    if not isinstance(base, dict):
        _fail(path, "set", "expected a mapping of dotted names to values", _line(doc, "set"))
    base = {**base, **(set_file or {})}
    raw = doc.get("scenarios") or {"default": {}}
    if not isinstance(raw, dict):
        _fail(path, "scenarios", "expected a mapping: name -> overrides (and duration:)", _line(doc, "scenarios"))
    scenarios = []
    for name, over in raw.items():
        over = dict(over or {})
        duration = over.pop("duration", 10.0)
        if not isinstance(duration, (int, float)) or not 0 < duration <= 3600:
            _fail(path, f"scenarios.{name}.duration", f"expected 0 < s <= 3600, got {duration!r}", _line(raw, name))
        scenarios.append(Scenario(str(name), over, float(duration)))
    vary_doc = doc.get("vary") or {}
    if not isinstance(vary_doc, dict):
        _fail(path, "vary", "expected a mapping: parameter -> distribution", _line(doc, "vary"))
    vary = [_vary(path, str(k), v, _line(vary_doc, k)) for k, v in vary_doc.items()]
    sampling = doc.get("sampling", "grid")
    if sampling not in ("grid", "random", "lhs"):
        _fail(path, "sampling", f"expected grid, random or lhs, got {sampling!r}", _line(doc, "sampling"))
    if sampling == "grid" and any(v.discrete is None for v in vary):
        cont = next(v.label for v in vary if v.discrete is None)
        _fail(path, f"vary.{cont}", "a continuous distribution needs sampling: random or lhs", _line(vary_doc, cont))
    samples = doc.get("samples", 20)
    seeds = doc.get("seeds", 1)
    for key, val, hi in (("samples", samples, MAX_CELLS), ("seeds", seeds, MAX_SEEDS)):
        if not isinstance(val, int) or isinstance(val, bool) or not 1 <= val <= hi:
            _fail(path, key, f"expected a whole number 1 to {hi}, got {val!r}", _line(doc, key))
    custom = _custom_metrics(path, doc.get("custom_metrics"), _line(doc, "custom_metrics"))
    metrics = doc.get("metrics", list(METRICS))
    own = custom is not None and isinstance(metrics, list) and all(isinstance(m, str) and IDENT.match(m) for m in metrics)
    if not isinstance(metrics, list) or not (own or set(metrics) <= set(METRICS)):
        odd = [m for m in metrics if m not in METRICS] if isinstance(metrics, list) else metrics
        _fail(path, "metrics", f"{odd!r}: expected a list of {', '.join(METRICS)}", _line(doc, "metrics"))
    margins = doc.get("margins")
    at = margins.get("open_at") if isinstance(margins, dict) else None
    if margins is not None and not (isinstance(at, str) or (isinstance(at, list) and at and all(isinstance(a, str)
                                                                                               for a in at))):
        _fail(path, "margins", "expected {open_at: SIGNAL} or {open_at: [SIGNAL, ...]} (the signals each loop is "
                               "opened at; the worst margins count)", _line(doc, "margins"))
    batch = doc.get("batch", 8)
    if not isinstance(batch, int) or isinstance(batch, bool) or not 1 <= batch <= 10_000:
        _fail(path, "batch", f"expected runs per task, 1 to 10000, got {batch!r}", _line(doc, "batch"))
    log = doc.get("log")
    if log is not None and (not isinstance(log, dict) or not isinstance(log.get("signals"), list) or not log["signals"]
                            or not all(isinstance(x, str) for x in log["signals"]) or set(log) - {"signals", "rate"}
                            or not isinstance(log.get("rate", 1.0), (int, float)) or log.get("rate", 1.0) <= 0):
        _fail(path, "log", "expected {signals: [NAME or COLUMN=signal, ...], rate: Hz}", _line(doc, "log"))
    seed = doc.get("seed", 0)
    study = Study(path, str(graph_path), base, scenarios, vary, sampling, samples, seeds, list(metrics), margins,
                  doc.get("scheduler"), seed, batch, doc.get("tune"), log)
    study.custom = custom
    study.lines = {"graph": _line(doc, "graph"), "set": _line(doc, "set"),
                   **{f"scenarios.{k}": _line(raw, k) for k in raw}, **{f"vary.{k}": _line(vary_doc, k) for k in vary_doc}}
    study.cells = draw_cells(study)
    if len(study.cells) > MAX_CELLS or study.runs > MAX_RUNS:
        _fail(path, "vary", f"{len(study.cells)} parameter sets, {study.runs} runs: more than the {MAX_CELLS} sets "
                            f"and {MAX_RUNS} runs a study may have")
    if check:
        check_against_graph(study)
    return study


