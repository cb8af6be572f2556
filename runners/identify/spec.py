"""An identification file: which recording, which model graph, which parameters, which error.

    recording: identify_session.mcap        # MCAP, rosbag2 folder or .db3 (paths relative to this file)
    model: graphs/identify_rig.yaml         # a graph whose inputs are fed from the recording
    inputs: {q_cmd: /q_cmd}                 # model input: recorded topic (as run --map)
    compare:                                # model output: recorded topic and weight (1 / the unit of error)
      meas: {topic: /meas, weight: 1000}    #   1000 per m: residuals in mm
      q: {topic: /joint_states, weight: 1000}
    set: {ball.x0: [0, 0, 0, 0]}            # fixed overrides of the model (how the recording started)
    with: {ball.inertia: custom}            # written into the overrides file beside the estimates
    parameters:                             # dotted name (NAME[i]: one element of a vector)
      camera.latency: {start: 0.033, bounds: [0, 0.2], step: 0.0333333333333}   # moves in whole steps
      ball.c: {start: 0.4, bounds: [0.05, 1.5]}
      firmware.bandwidth: {start: 60, bounds: [5, 300]}
    windows: [[0.5, 20]]                    # s from the recording's first sample (default: all of it)
    windows_from: recording                 # or inputs: the windows in s from an input's first change
    starts: 2                               # least-squares starts: the given one and others drawn in the bounds
    screen: 4                               # each stage's start: the best of this many points a parameter (Latin hypercube)
    seed: 0

A parameter with `step` takes whole multiples of it (a latency in camera frames): it is searched
over every one of its values in its bounds. Limits: MAX_PARAMETERS parameters, MAX_STARTS
starts, MAX_SCREEN screening points a parameter. Every problem is one line naming the file, the line and the key.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from plateflow import yaml_marks

MAX_PARAMETERS = 20
MAX_STARTS = 20
MAX_SCREEN = 50
KEYS = {"recording", "model", "inputs", "compare", "set", "with", "parameters", "windows", "windows_from", "starts", "screen", "seed", "doc"}
NAME = re.compile(r"^(?P<name>[A-Za-z_][\w.]*)(?:\[(?P<i>\d+)\])?$")
TOPIC = re.compile(r"^/[A-Za-z0-9_/]+$")


class IdentError(ValueError):
    """An identification file that cannot be run: the message names the file, the line and the key."""


@dataclass
class Parameter:
    name: str  # as written: motion.plate_offset[2]
    target: str  # the graph parameter: motion.plate_offset
    index: int | None  # the element, for a vector
    start: float
    lo: float
    hi: float
    step: float | None  # whole multiples of it (discrete)


@dataclass
class Compare:
    output: str
    topic: str
    weight: float
    noise: float | None = None  # the sensor's noise RMS, in the signal's units: a fit whose residual is far above it failed


@dataclass
class Ident:
    path: Path
    recording: Path
    model: Path
    inputs: dict[str, str]  # model input -> topic
    compare: list[Compare]
    overrides: dict
    parameters: list[Parameter]
    windows: list[tuple[float, float]]
    starts: int = 2
    seed: int = 0
    screen: int = 4  # points a free parameter, drawn by Latin hypercube, whose best starts each stage
    export: dict = field(default_factory=dict)  # `with:`
    lines: dict = field(default_factory=dict)
    windows_given: bool = False  # the windows are --window's, not the file's
    windows_from: str = "recording"  # the windows' origin: the recording's first sample, or an input's first change


def _fail(path, key: str, message: str, line: int | None):
    raise IdentError(f"{path}:{line}: {key}: {message}" if line else f"{path}: {key}: {message}")


def _line(doc, key) -> int | None:
    return doc.line_of(key) if hasattr(doc, "line_of") else None


def _number(path, key, v, line) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        _fail(path, key, f"expected a finite number, got {v!r}", line)
    return float(v)


def _file(path: Path, key: str, value, line) -> Path:
    if not isinstance(value, str) or not value:
        _fail(path, key, "expected a path", line)
    p = Path(value)
    if not p.is_absolute():
        p = path.parent / p
    if not p.exists():
        from plateflow.loader import shipped

        q = shipped(value)
        if not Path(q).exists():
            _fail(path, key, f"no such file or folder: {p}", line)
        p = Path(q)
    return p


def load_ident(path, recording: str | None = None, windows: list | None = None) -> Ident:
    """The identification file at path (graphs/examples/... also finds a shipped one from any folder);
    `recording` (relative to the current folder) and `windows` ([(FROM, TO)] in s) replace the
    file's, as `plateflow identify --recording --window` give them."""
    from plateflow.loader import shipped

    path = Path(shipped(path))
    doc = yaml_marks.load_file(path, IdentError)
    if not isinstance(doc, dict):
        _fail(path, "top level", "expected a mapping with recording:, model:, parameters:", 1)
    unknown = sorted(set(doc) - KEYS)
    if unknown:
        _fail(path, unknown[0], f"unknown key (known: {', '.join(sorted(KEYS))})", _line(doc, unknown[0]))
    for key in ("recording", "model", "inputs", "compare", "parameters"):
        if key not in doc:
            _fail(path, key, "missing", 1)
    if recording is not None:
        if not Path(recording).exists():
            raise IdentError(f"--recording: no such file or folder: {recording}")
        recording = Path(recording).resolve()
    else:
        recording = _file(path, "recording", doc["recording"], _line(doc, "recording"))
    model = _file(path, "model", doc["model"], _line(doc, "model"))

    inputs = doc["inputs"]
    if not isinstance(inputs, dict) or not inputs:
        _fail(path, "inputs", "expected a mapping of model inputs to recorded topics", _line(doc, "inputs"))
    for name, topic in inputs.items():
        if not isinstance(topic, str) or not TOPIC.match(topic):
            _fail(path, f"inputs.{name}", f"expected a ROS topic like /q_cmd, got {topic!r}", _line(inputs, name))

    compare = []
    comp = doc["compare"]
    if not isinstance(comp, dict) or not comp:
        _fail(path, "compare", "expected a mapping of model outputs to {topic, weight}", _line(doc, "compare"))
    for name, spec in comp.items():
        where, line = f"compare.{name}", _line(comp, name)
        if not isinstance(spec, dict) or set(spec) - {"topic", "weight", "noise"} or "topic" not in spec:
            _fail(path, where, "expected {topic: /TOPIC, weight: NUMBER, noise: NUMBER (optional)}", line)
        if not isinstance(spec["topic"], str) or not TOPIC.match(spec["topic"]):
            _fail(path, f"{where}.topic", f"expected a ROS topic, got {spec['topic']!r}", _line(spec, "topic") or line)
        weight = _number(path, f"{where}.weight", spec.get("weight", 1.0), _line(spec, "weight") or line)
        if weight <= 0:
            _fail(path, f"{where}.weight", "must be above 0", _line(spec, "weight") or line)
        noise = None
        if "noise" in spec:
            noise = _number(path, f"{where}.noise", spec["noise"], _line(spec, "noise") or line)
            if noise <= 0:
                _fail(path, f"{where}.noise", "must be above 0 (the sensor's noise RMS, in the signal's units)",
                      _line(spec, "noise") or line)
        compare.append(Compare(name, spec["topic"], weight, noise))

    overrides = doc.get("set") or {}
    if not isinstance(overrides, dict):
        _fail(path, "set", "expected a mapping of parameter names to values", _line(doc, "set"))
    export = doc.get("with") or {}
    if not isinstance(export, dict):
        _fail(path, "with", "expected a mapping of parameter names to values", _line(doc, "with"))

    params = []
    pdoc = doc["parameters"]
    if not isinstance(pdoc, dict) or not pdoc:
        _fail(path, "parameters", "expected a mapping of parameter names to {start, bounds}", _line(doc, "parameters"))
    if len(pdoc) > MAX_PARAMETERS:
        _fail(path, "parameters", f"{len(pdoc)} parameters, more than the {MAX_PARAMETERS} one fit may have",
              _line(doc, "parameters"))
    for name, spec in pdoc.items():
        where, line = f"parameters.{name}", _line(pdoc, name)
        m = NAME.match(str(name))
        if m is None:
            _fail(path, where, "expected a dotted parameter name, or NAME[i] for an element of a vector", line)
        if not isinstance(spec, dict) or set(spec) - {"start", "bounds", "step"} or not {"start", "bounds"} <= set(spec):
            _fail(path, where, "expected {start: NUMBER, bounds: [LO, HI]} (and step: for whole multiples)", line)
        start = _number(path, f"{where}.start", spec["start"], _line(spec, "start") or line)
        b = spec["bounds"]
        if not isinstance(b, list) or len(b) != 2:
            _fail(path, f"{where}.bounds", "expected [LO, HI]", _line(spec, "bounds") or line)
        lo, hi = (_number(path, f"{where}.bounds", v, _line(spec, "bounds") or line) for v in b)
        if not lo < hi or not lo <= start <= hi:
            _fail(path, where, f"expected LO < HI and the start within them, got start {start:g}, bounds [{lo:g}, {hi:g}]",
                  line)
        step = None
        if "step" in spec:
            step = _number(path, f"{where}.step", spec["step"], _line(spec, "step") or line)
            if step <= 0 or (hi - lo) / step > 1000:
                _fail(path, f"{where}.step", "expected a step above 0 with at most 1000 of them in the bounds", line)
        params.append(Parameter(str(name), m["name"], int(m["i"]) if m["i"] is not None else None, start, lo, hi, step))

    given, windows = windows, []
    wdoc = doc.get("windows") or []
    if not isinstance(wdoc, list):
        _fail(path, "windows", "expected a list of [FROM, TO] in s", _line(doc, "windows"))
    for i, w in enumerate(wdoc):
        line = wdoc.line_of(i) if hasattr(wdoc, "line_of") else _line(doc, "windows")
        if not isinstance(w, list) or len(w) != 2:
            _fail(path, f"windows[{i}]", "expected [FROM, TO] in s", line)
        a, b = (_number(path, f"windows[{i}]", v, line) for v in w)
        if not 0 <= a < b:
            _fail(path, f"windows[{i}]", f"expected 0 <= FROM < TO, got [{a:g}, {b:g}]", line)
        windows.append((a, b))
    if given is not None:
        for a, b in given:
            if not 0 <= a < b:
                raise IdentError(f"--window: expected 0 <= FROM < TO, got {a:g},{b:g}")
        windows = [(float(a), float(b)) for a, b in given]
    starts = doc.get("starts", 2)
    if isinstance(starts, bool) or not isinstance(starts, int) or not 1 <= starts <= MAX_STARTS:
        _fail(path, "starts", f"expected a whole number from 1 to {MAX_STARTS}", _line(doc, "starts"))
    windows_from = doc.get("windows_from", "recording")
    if windows_from not in ("recording", "inputs"):
        _fail(path, "windows_from", "expected recording (the windows from the recording's first sample) or inputs "
              "(from the first change of a model input: the first command)", _line(doc, "windows_from"))
    screen = doc.get("screen", 4)
    if isinstance(screen, bool) or not isinstance(screen, int) or not 0 <= screen <= MAX_SCREEN:
        _fail(path, "screen", f"expected a whole number from 0 (no screening) to {MAX_SCREEN}", _line(doc, "screen"))
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        _fail(path, "seed", "expected a whole number", _line(doc, "seed"))
    lines = {f"parameters.{p.name}": _line(pdoc, p.name) for p in params}
    lines.update({f"compare.{c.output}": _line(comp, c.output) for c in compare})
    lines.update({f"inputs.{n}": _line(inputs, n) for n in inputs})
    lines.update(model=_line(doc, "model"), recording=_line(doc, "recording"), set=_line(doc, "set"),
                 windows_from=_line(doc, "windows_from"))
    lines.update({f"windows[{i}]": (wdoc.line_of(i) if hasattr(wdoc, "line_of") else _line(doc, "windows"))
                  for i in range(len(wdoc))})
    plain = lambda d: json.loads(json.dumps(d))  # noqa: E731  (the loader's marked containers as plain ones)
    return Ident(path, recording, model, dict(inputs), compare, plain(overrides), params, windows, starts=starts, seed=seed,
                 screen=screen, windows_from=windows_from, lines=lines, export=plain(export), windows_given=given is not None)
