"""The command line as a new user meets it: the overview, --version, help on every option."""

import argparse
import subprocess
import sys

import pytest

import plateflow
from plateflow.runners.cli import COMMANDS, parser


def run(*args):
    return subprocess.run([sys.executable, "-m", "plateflow", *args], capture_output=True, text=True, timeout=60)


def test_no_arguments_lists_the_commands_and_the_readme_examples():
    r = run()
    assert r.returncode == 2 and r.stderr == ""
    for name, _ in COMMANDS:
        assert f"\n  {name} " in r.stdout
    assert "plateflow run graphs/sim_closed_loop.yaml --plot step.png" in r.stdout
    assert "python -m pytest -q" in r.stdout


def test_version():
    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"plateflow {plateflow.__version__}"


def _subparsers():
    (sub,) = [a for a in parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return sub.choices


def test_every_command_is_in_the_overview():
    assert sorted(_subparsers()) == sorted(name for name, _ in COMMANDS)


@pytest.mark.parametrize("name", [name for name, _ in COMMANDS])
def test_every_option_has_help_and_every_command_examples(name):
    p = _subparsers()[name]
    for action in p._actions:
        assert action.help, f"{name} {action.option_strings or action.dest} has no help text"
    assert "examples:\n  plateflow " in p.format_help() or "examples:\n  #" in p.format_help()


def test_blocks_of_an_unknown_type_is_an_error():
    r = run("blocks", "nosuch")
    assert r.returncode == 2 and "blocks nosuch: no such block type (known: arm_firmware," in r.stderr


def _examples():
    """Every `plateflow COMMAND GRAPH ...` example in the README, the docs and the commands' help."""
    import re

    from conftest import doc_text

    lines = [line.strip() for line in doc_text().splitlines() if line.startswith("    plateflow ")]
    for p in _subparsers().values():
        lines += [line.strip() for line in (p.epilog or "").splitlines() if line.strip().startswith("plateflow ")]
    out = []
    for line in lines:
        words = line.split("#")[0].split("|")[0].split()
        if words[1] in ("study", "tune", "identify"):  # not a graph: tests/test_study.py and test_identify.py load the shipped ones
            continue
        graph = next((w for w in words[2:] if w.endswith(".yaml") and words[words.index(w) - 1] != "--set-file"), None)
        if words[1] == "emulate-robot":
            graph = "graphs/robot_emulator.yaml"
        if graph == "my_loop.yaml":  # the copy docs/first-graph.md makes: test_readme.py walks that page in its order
            continue
        if graph:
            sets = [w for a, w in zip(words, words[1:]) if a == "--set"]
            out.append(pytest.param(graph, sets, id=re.sub(r"\s+", " ", line)[:90]))
    return out


@pytest.mark.parametrize("graph, sets", _examples())
def test_every_documented_example_names_a_graph_and_overrides_that_load(graph, sets, capsys):
    from conftest import ROOT

    from plateflow.runners.cli import main

    argv = ["check", str(ROOT / graph)] + [x for s in sets for x in ("--set", s)]
    assert main(argv) == 0, capsys.readouterr().err


def test_speed_and_change_texts():
    from plateflow.runners.cli import change_text, speed_text

    assert speed_text(0.4, 1.0) == "0.4x" and speed_text(3.42, 1.0) == "3.4x" and speed_text(212.3, 1.0) == "212x"
    assert change_text(5.02, 3.64) == " (-27.5 %)" and change_text(2.0, 3.0) == " (+50.0 %)"
    assert change_text(0.0, 0.0) == ""


def test_check_names_each_wire_from_a_faster_block(tmp_path, capsys):
    """A camera at 60 Hz into an estimator at 30 Hz: check lists that wire, 1 in 2 frames seen
    (the margins do not change, so nothing else would say so); at 30 Hz into 30 Hz it is not listed."""
    from conftest import ROOT

    from plateflow.runners.cli import main

    text = (ROOT / "graphs" / "sim_closed_loop.yaml").read_text()
    g = tmp_path / "fast_camera.yaml"
    g.write_text(text.replace("dropout: 0.0, seed: 0, rate: 30}", "dropout: 0.0, seed: 0, rate: 60}"))
    assert main(["check", str(g)]) == 0
    out = capsys.readouterr().out
    assert "camera.meas (60 Hz) -> estimator.meas (30 Hz): 1 in 2" in out
    assert main(["check", str(ROOT / "graphs" / "sim_closed_loop.yaml")]) == 0
    assert "camera.meas" not in capsys.readouterr().out.split("rate changes")[1]


def test_an_overrides_file_is_written_whole_or_left_as_it_was(tmp_path, monkeypatch):
    """write_whole (identify's and tune's overrides files): the new text replaces the old at once;
    interrupted before the rename (Ctrl-C, here raised by os.replace), the old file is left as
    it was and no part of the new one lies beside it."""
    import os

    from plateflow.runners.cli import options

    out = tmp_path / "o.yaml"
    out.write_text("ctl.kp: 1.0\n")
    options.write_whole(out, "ctl.kp: 1.5\n")
    assert out.read_text() == "ctl.kp: 1.5\n"

    def interrupted(src, dst):
        raise KeyboardInterrupt
    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        options.write_whole(out, "ctl.kp: 2.0\n")
    assert out.read_text() == "ctl.kp: 1.5\n" and [f.name for f in tmp_path.iterdir()] == ["o.yaml"]
