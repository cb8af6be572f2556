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


def _validator(env=None):
    r = subprocess.run([sys.executable, "-m", "plateflow", "schema"], capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 0, r.stderr
    schema = json.loads(r.stdout)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.fixture(scope="module")
def validator():
    return _validator()


@pytest.fixture(scope="module")
def validator_with_notch(tmp_path_factory):
    """The schema where the example's notch package is installed (a distribution of the test's own)."""
    from test_open_framework import EXAMPLE, fake_distribution

    env = fake_distribution(tmp_path_factory.mktemp("site"), "plateflow-notch", EXAMPLE / "notch_package" /
                            "plateflow_notch.py", "plateflow_notch", {"lab_notch": "plateflow_notch:Notch"})
    return _validator(env)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_shipped_graph_validates(validator, validator_with_notch, path):
    """Where its block types are installed: the notch example's come from a package."""
    v = validator_with_notch if "notch" in path.name else validator
    errors = [e.message for e in v.iter_errors(yaml.safe_load(path.read_text()))]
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
    ({"blocks": {"kin": {"type": "kinematics", "q_home": [0, 0, 0, 0, 0]}}}, "is too short"),
    ({"blocks": {"lp": {"type": "lowpas"}}}, "'lowpas' is not one of"),
])
def test_wrong_graphs_fail(validator, change, words):
    doc = {**BASE, **change}
    messages = [e.message for e in validator.iter_errors(doc)]
    messages += [c.message for e in validator.iter_errors(doc) for c in (e.context or [])]
    assert any(words in m for m in messages), messages


def test_shared_parameter_references_and_types_of_ones_own_with_imports_pass(validator):
    """$kp is a reference the loader resolves; a type of the user's own, from the file's
    `imports:`, is not known to the schema of the shipped library, so it passes there (the
    loader checks it)."""
    doc = {**BASE, "imports": ["my_blocks.py"], "params": {"kp": 1.0},
           "blocks": {"pid_x": {"type": "pid", "kp": "$kp"}, "mine": {"type": "my_notch"}}}
    assert [e.message for e in validator.iter_errors(doc)] == []



def test_a_vector_parameter_of_the_wrong_length_is_an_error_naming_it(tmp_path):
    """The loader (the schema cannot know a size set by another parameter): q_home of 5."""
    g = tmp_path / "g.yaml"
    g.write_text("rate: 30\nblocks:\n  kin: {type: kinematics, q_home: [0, 0, 0, 0, 0]}\n")
    r = subprocess.run([sys.executable, "-m", "plateflow", "check", str(g)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and f"{g}:3: kin.q_home: bad parameter: expected 6 numbers, got [0, 0, 0, 0, 0]" in r.stderr, r.stderr
