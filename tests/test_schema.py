"""The JSON Schema of graph files (`plateflow schema`): every shipped graph validates, and what
one line of a graph file gets wrong fails with the validator pointing at it."""

import json
import subprocess
import sys

import jsonschema
import pytest
import yaml
from conftest import ROOT

SHIPPED = sorted(ROOT.glob("graphs/*.yaml")) + sorted(ROOT.glob("examples/**/*.yaml"))


@pytest.fixture(scope="module")
def validator():
    r = subprocess.run([sys.executable, "-m", "plateflow", "schema"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    schema = json.loads(r.stdout)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_shipped_graph_validates(validator, path):
    errors = [e.message for e in validator.iter_errors(yaml.safe_load(path.read_text()))]
    assert errors == []


BASE = {"rate": 30, "blocks": {"pid_x": {"type": "pid", "kp": 1.3}, "ctl": {"include": "c.yaml", "set": {"kp": 1}}},
        "connections": ["X -> error.X", "error.e_p[0] -> pid_x.e_p"]}


@pytest.mark.parametrize("change, words", [
    ({"rate": 0}, "less than or equal to the minimum of 0"),
    ({"rate": "fast"}, "is not of type 'number'"),
    ({"colour": "red"}, "Additional properties"),
    ({"blocks": {"pid_x": {"type": "pid", "kp": "fast"}}}, "is not valid under any of the given schemas"),
    ({"blocks": {"pid_x": {"type": "pid", "kp": -1}}}, "is not valid under any of the given schemas"),
    ({"blocks": {"pid_x": {"type": "pid", "kpp": 1}}}, "Additional properties are not allowed ('kpp'"),
    ({"blocks": {"pid_x": {"type": "pid", "derivative": "forward"}}}, "is not valid under any of the given schemas"),
    ({"blocks": {"pid_x": {"kp": 1}}}, "'type' is a required property"),
    ({"blocks": {"ctl": {"include": "c.yaml", "kp": 1}}}, "Additional properties are not allowed ('kp'"),
    ({"blocks": {"clip": {"type": "clip", "every": 0}}}, "less than the minimum of 1"),
    ({"connections": ["X error.X"]}, "does not match"),
    ({"connections": ["X -> error.X[0]"]}, "does not match"),
    ({"imports": "my_lab"}, "is not of type 'array'"),
])
def test_wrong_graphs_fail(validator, change, words):
    doc = {**BASE, **change}
    messages = [e.message for e in validator.iter_errors(doc)]
    messages += [c.message for e in validator.iter_errors(doc) for c in (e.context or [])]
    assert any(words in m for m in messages), messages


def test_shared_parameter_references_and_unknown_types_pass(validator):
    """$kp is a reference the loader resolves; a type of the user's own is not known to the
    schema of the shipped library, so it is not rejected there (the loader checks it)."""
    doc = {**BASE, "params": {"kp": 1.0}, "blocks": {"pid_x": {"type": "pid", "kp": "$kp"}, "mine": {"type": "my_notch"}}}
    assert [e.message for e in validator.iter_errors(doc)] == []
