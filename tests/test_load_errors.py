"""Every load-time check: the message names the file, the line, the block and the port."""

import subprocess
import sys

import numpy as np
import pytest

import plateflow
from plateflow import GraphError

GOOD = """\
name: small
rate: 100
inputs:
  u: {shape: [2], unit: rad}
outputs:
  y: {shape: [2], unit: rad}
blocks:
  lp: {type: lowpass, n: 2, tau: 0.1}
  clip: {type: clip, n: 2, limit: 0.5}
connections:
  - u -> lp.u
  - lp.y -> clip.u
  - clip.y -> y
"""


def problems(write_graph, text, overrides=None, name="g.yaml"):
    path = write_graph(text, name)
    with pytest.raises(GraphError) as e:
        plateflow.load_graph(path, overrides)
    return path, [str(p) for p in e.value.problems]


def test_good_graph_loads(write_graph):
    g = plateflow.load_graph(write_graph(GOOD))
    assert g.order == ["lp", "clip"]


def test_unknown_block_type(write_graph):
    path, msgs = problems(write_graph, GOOD.replace("type: clip", "type: clamp"))
    assert msgs == [f"{path}:9: clip: unknown block type 'clamp' (known: " + msgs[0].split("(known: ")[1]]


def test_a_block_type_one_typo_away_is_suggested(write_graph):
    """`camra`, `lowpas`: the message names the nearest known type; a name near none (`clamp`
    above) gets no guess."""
    path, msgs = problems(write_graph, GOOD.replace("type: clip", "type: lowpas"))
    assert msgs[0].startswith(f"{path}:9: clip: unknown block type 'lowpas': did you mean 'lowpass'? (known: ")
    path, msgs = problems(write_graph, GOOD.replace("type: clip", "type: camra"))
    assert "unknown block type 'camra': did you mean 'camera'?" in msgs[0]


def test_unknown_port(write_graph):
    path, msgs = problems(write_graph, GOOD.replace("lp.y -> clip.u", "lp.out -> clip.u"))
    assert msgs[0] == f"{path}:12: lp.out: unknown port: lp (lowpass) has outputs y"
    path, msgs = problems(write_graph, GOOD.replace("lp.y -> clip.u", "lp.y -> clip.x"))
    assert f"{path}:12: clip.x: unknown port: clip (clip) has inputs u" in msgs


def test_unconnected_input(write_graph):
    path, msgs = problems(write_graph, GOOD.replace("  - lp.y -> clip.u\n", ""))
    assert f"{path}:9: clip.u: input is not connected" in msgs


def test_two_sources_into_one_input(write_graph):
    path, msgs = problems(write_graph, GOOD + "  - u -> clip.u\n")
    assert msgs == [f"{path}:14: clip.u: two sources into one input: lp.y (line 12) and u"]


def test_shape_mismatch(write_graph):
    path, msgs = problems(write_graph, GOOD.replace("clip: {type: clip, n: 2", "clip: {type: clip, n: 3"))
    assert f"{path}:12: clip.u: shape mismatch: lp.y is [2], expected [3]" in msgs


def test_unit_mismatch(write_graph):
    text = GOOD.replace("u: {shape: [2], unit: rad}", "u: {shape: [2], unit: m}")
    path, msgs = problems(write_graph, text)
    assert msgs == [f"{path}:13: y: unit mismatch: clip.y is m, graph output y is rad"]  # generic ports carried m


def test_unit_mismatch_into_a_typed_port(write_graph):
    text = """\
rate: 30
inputs:
  e: {unit: rad}
  v: {unit: m/s}
outputs:
  u: {unit: rad}
blocks:
  pid: {type: pid}
connections:
  - e -> pid.e_p
  - v -> pid.e_v
  - pid.u -> u
"""
    path, msgs = problems(write_graph, text)
    assert msgs == [f"{path}:10: pid.e_p: unit mismatch: e is rad, expected m"]


@pytest.mark.parametrize("edit, line, name, message", [
    ("tau: -0.1", 8, "lp.tau", "bad parameter: expected > 0.0, got -0.1"),
    ("tau: fast", 8, "lp.tau", "bad parameter: expected a number, got 'fast'"),
    ("taux: 0.1", 8, "lp.taux", "unknown parameter of lowpass (parameters: n, tau)"),
])
def test_bad_parameter(write_graph, edit, line, name, message):
    text = GOOD.replace("tau: 0.1", edit)
    path, msgs = problems(write_graph, text)
    assert f"{path}:{line}: {name}: {message}" in msgs


def test_bad_override_names_the_option(write_graph):
    _, msgs = problems(write_graph, GOOD, {"lp.tua": 1.0})
    assert msgs == ["overrides: lp.tua: unknown parameter of lowpass (parameters: n, tau)"]  # the API's dict
    _, msgs = problems(write_graph, GOOD, {"lp.tau": 0.0})
    assert msgs == ["overrides: lp.tau: bad parameter: expected > 0.0, got 0.0"]


def test_duplicate_block_id(write_graph):
    text = GOOD.replace("  clip: {type: clip, n: 2, limit: 0.5}\n",
                        "  clip: {type: clip, n: 2, limit: 0.5}\n  clip: {type: clip, n: 2}\n")
    path, msgs = problems(write_graph, text)
    assert msgs == [f"{path}:10: clip: duplicate key: clip is defined twice (first on line 9)"]


def test_algebraic_loop_is_printed_as_its_cycle(write_graph):
    text = """\
rate: 100
inputs: {u: {unit: m}}
outputs: {y: {unit: m}}
blocks:
  cmp: {type: sum, ka: 1.0, kb: -1.0}
  k: {type: gain, k: 0.5}
connections:
  - u -> cmp.a
  - k.y -> cmp.b
  - cmp.y -> k.u
  - k.y -> y
"""
    path, msgs = problems(write_graph, text)
    assert msgs == [f"{path}:9: k: algebraic loop: k.y -> cmp.y -> k.y (every block on it feeds through; "
                    "break it with a block whose output depends on state only)"]


def test_loop_through_a_delay_is_not_algebraic(write_graph):
    # y = lp(u - z^-1 y): a feedback loop, closed through the delay's state-only output
    text = """\
rate: 100
inputs: {u: {unit: m}}
outputs: {y: {unit: m}}
blocks:
  cmp: {type: sum, ka: 1.0, kb: -1.0}
  k: {type: gain, k: 0.5}
  z: {type: delay}
connections:
  - u -> cmp.a
  - z.y -> cmp.b
  - cmp.y -> k.u
  - k.y -> z.u
  - k.y -> y
"""
    g = plateflow.load_graph(write_graph(text))
    assert g.order == ["z", "cmp", "k"]  # the state-only output first
    ys = [g.step({"u": 1.0})["y"] for _ in range(4)]
    # y[n] = 0.5 (1 - y[n-1]), y[-1] = 0: 0.5, 0.25, 0.375, 0.3125
    assert ys == [0.5, 0.25, 0.375, 0.3125]


def test_feedthrough_is_per_port_not_per_block(write_graph):
    # the same loop with the gain and comparator included as a subsystem: no false loop
    write_graph("""\
rate: 100
inputs: {a: {unit: m}, b: {unit: m}}
outputs: {y: {unit: m}}
blocks:
  cmp: {type: sum, ka: 1.0, kb: -1.0}
  k: {type: gain, k: 0.5}
connections:
  - a -> cmp.a
  - b -> cmp.b
  - cmp.y -> k.u
  - k.y -> y
""", "inner.yaml")
    g = plateflow.load_graph(write_graph("""\
rate: 100
inputs: {u: {unit: m}}
outputs: {y: {unit: m}}
blocks:
  ctl: {include: inner.yaml}
  z: {type: delay}
connections:
  - u -> ctl.a
  - z.y -> ctl.b
  - ctl.y -> z.u
  - ctl.y -> y
"""))
    assert [g.step({"u": 1.0})["y"] for _ in range(3)] == [0.5, 0.25, 0.375]
    assert "ctl.k.y" in g.signal_names


def test_missing_and_cyclic_include(write_graph, tmp_path):
    path, msgs = problems(write_graph, "rate: 30\nblocks:\n  sub: {include: nowhere.yaml}\n")
    assert msgs[0].startswith(f"{path}:3: sub: cannot read {tmp_path}/nowhere.yaml")
    write_graph("rate: 30\nblocks:\n  b: {include: a.yaml}\n", "b.yaml")
    path, msgs = problems(write_graph, "rate: 30\nblocks:\n  a: {include: b.yaml}\n", name="a.yaml")
    assert msgs == [f"{tmp_path}/b.yaml:3: include: cyclic include: {path} -> {tmp_path}/b.yaml -> {tmp_path}/a.yaml"]


def test_include_rate_runs_the_subsystem_at_that_rate_and_every_is_refused(write_graph, tmp_path):
    write_graph("rate: 20\ninputs: {u: {}}\noutputs: {y: {}}\nblocks:\n  lp: {type: lowpass, n: 0, tau: 0.1}\n"
                "connections:\n  - u -> lp.u\n  - lp.y -> y\n", "sub.yaml")
    top = "rate: 100\ninputs: {u: {}}\noutputs: {y: {}}\nblocks:\n  s: {include: sub.yaml%s}\n" \
          "connections:\n  - u -> s.u\n  - s.y -> y\n"
    assert plateflow.load_graph(write_graph(top % "")).blocks["s.lp"].dt == pytest.approx(1 / 20)
    assert plateflow.load_graph(write_graph(top % ", rate: 50")).blocks["s.lp"].dt == pytest.approx(1 / 50)
    path, msgs = problems(write_graph, top % ", rate: 30")
    assert msgs == [f"{path}:5: s: subsystem rate 30 Hz does not divide the base rate 100 Hz "
                    "(expected the base rate to be a whole multiple of every included rate)"]
    path, msgs = problems(write_graph, top % ", every: 2")
    assert msgs == [f"{path}:5: s: a subsystem takes `rate:` (Hz), not `every:`"]


def test_base_rate_override_scales_every_block():
    from conftest import CONTROLLER

    g = plateflow.load_graph(CONTROLLER, rate=500)
    assert g.rate == 500 and g.blocks["pid_x"].dt == pytest.approx(0.002) and g.blocks["lowpass"].dt == 0.002


def test_malformed_yaml(write_graph):
    path, msgs = problems(write_graph, GOOD.replace("  - u -> lp.u", "  - u -> lp.u: [", 1))
    assert len(msgs) == 1 and msgs[0].startswith(f"{path}:12: malformed YAML: ")


def test_all_problems_of_a_load_are_reported_together_sorted(write_graph):
    text = GOOD.replace("type: clip", "type: clamp").replace("tau: 0.1", "tau: -1").replace("- u -> lp.u", "- w -> lp.u")
    path, msgs = problems(write_graph, text)
    lines = [int(m.split(":")[1]) for m in msgs]
    assert lines == sorted(lines) and {8, 9, 11} <= set(lines)


def test_cli_exits_2_without_traceback(write_graph):
    path = write_graph(GOOD.replace("type: clip", "type: clamp"))
    r = subprocess.run([sys.executable, "-m", "plateflow", "check", str(path)], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and f"{path}:9: clip: unknown block type 'clamp'" in r.stderr


def test_a_block_fed_by_its_own_output_is_an_algebraic_loop(write_graph):
    """The shortest loop there is: one feedthrough block wired to itself (two nodes on the
    port-level graph: its input and its output)."""
    _, msgs = problems(write_graph, "rate: 10\nblocks:\n  k: {type: gain, k: 2.0}\nconnections: [k.y -> k.u]\n")
    assert msgs == [f"{msgs[0].split(':')[0]}:4: k: algebraic loop: k.y -> k.y (every block on it feeds through; "
                    "break it with a block whose output depends on state only)"]


def test_a_vector_parameter_sized_by_an_int_declared_after_it(write_graph, tmp_path):
    """Integer parameters are resolved first, whatever the declaration order, so a vector sized
    by one validates against its value."""
    (tmp_path / "late.py").write_text(
        "import plateflow\n\n@plateflow.register('late_sized')\nclass Late(plateflow.Block):\n"
        "    outputs = (plateflow.Port('y', ('n',), '1'),)\n"
        "    params = (plateflow.Param('w', 'vector', [1.0, 2.0, 3.0], 'weights', size='n'),\n"
        "              plateflow.Param('n', 'int', 3, 'size', lo=1, hi=10))\n"
        "    def output(self):\n        return self.w.copy()\n")
    text = "rate: 10\nimports: [./late.py]\noutputs: {y: {shape: [2]}}\nblocks:\n  b: {type: late_sized, n: 2, w: [5, 6]}\nconnections: [b.y -> y]\n"
    g = plateflow.load_graph(write_graph(text))
    np.testing.assert_array_equal(g.step()["y"], [5.0, 6.0])
    _, msgs = problems(write_graph, text.replace("w: [5, 6]", "w: [5, 6, 7]"))
    assert "b.w: bad parameter: expected 2 numbers" in msgs[0]


BLOCK_WITH_STATE = '''\
import plateflow


@plateflow.register("{type}")
class RateLimit(plateflow.Block):
    inputs = (plateflow.Port("u", (), "1"),)
    outputs = (plateflow.Port("y", (), "1"),)
    params = (plateflow.Param("slew", "float", 10.0, "max change a second"),)
    feedthrough = {{"y": ("u",)}}

    def configure(self):
        self._step = self.slew * self.dt

    def reset(self):
{reset}

    def output(self, u):
        y = min(max(u, self.y_prev - self._step), self.y_prev + self._step)
        self.y_prev = y
        return y
'''


@pytest.mark.parametrize("reset, reported", [
    ("        pass", True),  # the RateLimit: y_prev set by output() itself, after reading it
    ("        self.y_prev = 0.0", False),
])
def test_an_attribute_a_block_reads_before_anything_sets_it_is_a_load_error(write_graph, tmp_path, reset, reported):
    """`check` names the file, the line, the block and the attribute, before a run reaches the
    AttributeError; what configure() sets (self._step) is set before the first tick, and is not
    reported; with reset() setting y_prev the graph loads and limits the rate."""
    type_name = "rate_limit_" + ("bad" if reported else "good")
    (tmp_path / "ratelimit.py").write_text(BLOCK_WITH_STATE.format(type=type_name, reset=reset))
    text = (f"rate: 10\nimports: [./ratelimit.py]\ninputs: {{u: {{unit: '1'}}}}\noutputs: {{y: {{unit: '1'}}}}\n"
            f"blocks:\n  lim: {{type: {type_name}, rate: 10}}\nconnections: [u -> lim.u, lim.y -> y]\n")
    if reported:
        path, msgs = problems(write_graph, text)
        assert msgs == [f"{path}:6: lim: block type {type_name}: output() reads self.y_prev, which neither setup() nor "
                        "reset() sets: a block's state is set in reset(), each run, before its first tick (see the "
                        "blocks guide)"]
        r = subprocess.run([sys.executable, "-m", "plateflow", "check", str(path)], capture_output=True, text=True)
        assert r.returncode == 2 and "reads self.y_prev" in r.stderr and "Traceback" not in r.stderr
    else:
        g = plateflow.load_graph(write_graph(text))
        assert [g.step({"u": 5.0})["y"] for _ in range(3)] == pytest.approx([1.0, 2.0, 3.0])
