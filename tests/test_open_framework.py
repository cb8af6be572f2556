"""Block types from the user's own code: a graph's `imports:` (a local file or a module) and the
`plateflow.blocks` entry-point group of an installed package; clashes and failures as load errors.

The entry-point route runs in a subprocess with a fake distribution on PYTHONPATH (a module and
a dist-info folder with entry_points.txt), which importlib.metadata reads as an installed package.
"""

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import CONTROLLER, ROOT

import plateflow

EXAMPLE = ROOT / "examples" / "custom_block"
REPLAY = ROOT / "graphs" / "examples" / "step_replay.csv"


def cli(*args, cwd=ROOT, env=None):
    return subprocess.run([sys.executable, "-m", "plateflow", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def fake_distribution(site: Path, name: str, module_src: Path | str, module: str, entry_points: dict[str, str]):
    """An installed-looking distribution: the module plus NAME-0.1.dist-info with its entry points."""
    site.mkdir(parents=True, exist_ok=True)
    if isinstance(module_src, Path):
        shutil.copy(module_src, site / f"{module}.py")
    else:
        (site / f"{module}.py").write_text(module_src)
    info = site / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[plateflow.blocks]\n" + "".join(f"{k} = {v}\n" for k, v in entry_points.items()))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")])
    return env


# --- a local file -------------------------------------------------------------------------------

def test_local_block_file_runs_and_matches_a_hand_written_slew_limit(tmp_path):
    """examples/custom_block: the shipped controller, then the user's slew limiter, replayed.
    Expected: the shipped controller's targets on the same recording, slew-limited by hand."""
    out = tmp_path / "out.csv"
    r = cli("run", EXAMPLE / "slew_limited_controller.yaml", "--inputs", REPLAY, "--log", out)
    assert r.returncode == 0, r.stderr
    got = np.loadtxt(out, delimiter=",", skiprows=1)[:, 1:]

    r = cli("run", CONTROLLER, "--inputs", REPLAY, "--log", tmp_path / "ref.csv")
    assert r.returncode == 0, r.stderr
    ref = np.loadtxt(tmp_path / "ref.csv", delimiter=",", skiprows=1)[:, 1:]
    step = 0.5 / 30  # max_rate 0.5 rad/s at 30 Hz
    y = ref[0].copy()
    expected = [y.copy()]
    for target in ref[1:]:
        y = y + np.clip(target - y, -step, step)
        expected.append(y.copy())
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert np.abs(np.diff(got, axis=0)).max() <= step + 1e-12
    assert np.abs(ref - got).max() > 1e-3  # the limit was active somewhere: the test can tell


def test_blocks_lists_a_local_type_with_its_origin():
    r = cli("blocks", "--import", "examples/custom_block/slew_limiter.py", "slew_limiter")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == "slew_limiter  [file examples/custom_block/slew_limiter.py]"
    assert "par max_rate: float in (0.0, inf], default 1.0" in r.stdout


def test_a_module_on_sys_path(write_graph, tmp_path):
    (tmp_path / "lab_blocks.py").write_text(
        "import plateflow\n\n"
        "@plateflow.register('lab_double')\n"
        "class Double(plateflow.Block):\n"
        "    '''y = 2 u.'''\n"
        "    inputs = (plateflow.Port('u', (), 'm'),)\n"
        "    outputs = (plateflow.Port('y', (), 'm'),)\n"
        "    def output(self, u):\n"
        "        return 2.0 * u\n")
    g = write_graph("rate: 10\nimports: [lab_blocks]\ninputs: {u: {unit: m}}\noutputs: {y: {unit: m}}\n"
                    "blocks:\n  d: {type: lab_double}\nconnections: [u -> d.u, d.y -> y]\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run([sys.executable, "-c", f"import plateflow; g = plateflow.load_graph({str(g)!r}); "
                        "print(g.step({'u': 1.25})['y'], plateflow.registry.origin('lab_double'))"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["2.5", "module", "lab_blocks"]


def test_importing_the_same_file_twice_registers_once(tmp_path):
    a = tmp_path / "a.yaml"
    a.write_text((EXAMPLE / "slew_limited_controller.yaml").read_text()
                 .replace("./slew_limiter.py", str(EXAMPLE / "slew_limiter.py"))
                 .replace("../../graphs/ball_on_plate_pid.yaml", str(CONTROLLER)))
    g1, g2 = plateflow.load_graph(a), plateflow.load_graph(a)
    assert type(g1.blocks["slew"]) is type(g2.blocks["slew"])


def test_an_edited_block_file_in_a_new_folder_is_a_new_version_and_an_unchanged_copy_the_same_class(tmp_path):
    """What a long-lived study worker sees: each task's graph in a new temporary folder. The same
    ./trim.py copied unchanged is the same class; edited (factor 2 -> 3) it loads as a new
    version whose class the graph then runs (3 * 1.5 = 4.5); the first copy again: factor 2."""
    def folder(name, factor):
        d = tmp_path / name
        _block_file(d / "trim.py", "pf_trim_versions", factor)
        (d / "g.yaml").write_text("rate: 10\nimports: [./trim.py]\ninputs: {u: {unit: m}}\noutputs: {y: {unit: m}}\n"
                                  "blocks:\n  t: {type: pf_trim_versions}\nconnections: [u -> t.u, t.y -> y]\n")
        return d / "g.yaml"

    one, same, edited = folder("one", 2.0), folder("same", 2.0), folder("edited", 3.0)
    g1, g2 = plateflow.load_graph(one), plateflow.load_graph(same)
    assert type(g1.blocks["t"]) is type(g2.blocks["t"]) and g2.step({"u": 1.5})["y"] == 3.0
    g3 = plateflow.load_graph(edited)
    assert type(g3.blocks["t"]) is not type(g1.blocks["t"]) and g3.step({"u": 1.5})["y"] == 4.5
    assert plateflow.load_graph(one).step({"u": 1.5})["y"] == 3.0


# --- clashes and failures -----------------------------------------------------------------------

def test_a_type_registered_twice_names_both_origins(write_graph, tmp_path):
    for stem in ("one", "two"):
        (tmp_path / f"{stem}.py").write_text(
            "import plateflow\n\n@plateflow.register('twice')\nclass T(plateflow.Block):\n"
            "    outputs = (plateflow.Port('y', (), '1'),)\n    def output(self):\n        return 1.0\n")
    (tmp_path / "clash.py").write_text(
        "import plateflow\n\n@plateflow.register('pid')\nclass MyPid(plateflow.Block):\n"
        "    def output(self):\n        return None\n")
    g = write_graph("rate: 10\nimports:\n  - ./one.py\n  - ./two.py\n  - ./clash.py\nblocks: {}\n")
    r = cli("check", g)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.splitlines()
    assert lines[0] == (f"{g}:4: imports: cannot import ./two.py: block type 'twice' registered twice: "
                        "by file ./one.py and by file ./two.py")
    assert lines[1].startswith(f"{g}:5: imports: cannot import ./clash.py: block type 'pid' registered twice: "
                               "by plateflow (plateflow.blocks.control.pid) and by file ./clash.py")


def test_a_module_that_fails_to_import_is_a_load_error_at_its_line(write_graph, tmp_path):
    (tmp_path / "broken.py").write_text("import math\nraise RuntimeError('the lab forgot a calibration file')\n")
    g = write_graph("rate: 10\nimports: [./broken.py, no_such_module_anywhere, ./missing.py]\nblocks: {}\n")
    r = cli("check", g)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.splitlines() == [
        f"{g}:2: imports: cannot import ./broken.py: RuntimeError: the lab forgot a calibration file",
        f"{g}:2: imports: cannot import ./missing.py: no such file: {tmp_path / 'missing.py'}",
        f"{g}:2: imports: cannot import no_such_module_anywhere: ModuleNotFoundError: "
        "No module named 'no_such_module_anywhere'",
    ]


def test_imports_must_be_a_list_of_names(write_graph):
    r = cli("check", write_graph("rate: 10\nimports: my_lab.blocks\nblocks: {}\n"))
    assert r.returncode == 2
    assert ":2: imports: expected a list of modules (my_lab.blocks) or .py files relative to the graph" in r.stderr


def test_a_parameter_named_like_a_graph_key_is_refused(write_graph, tmp_path):
    """A block parameter called `rate` would be read as the block's run rate: refused at once."""
    (tmp_path / "bad.py").write_text(
        "import plateflow\n\n@plateflow.register('ratey')\nclass R(plateflow.Block):\n"
        "    params = (plateflow.Param('rate', 'float', 1.0, 'oops'),)\n")
    r = cli("check", write_graph("rate: 10\nimports: [./bad.py]\nblocks: {}\n"))
    assert r.returncode == 2
    assert "parameter name 'rate' is reserved for the graph file (type, include, set, every, rate, doc)" in r.stderr


# --- an installed package's entry point ----------------------------------------------------------

def _notch_env(tmp_path, entry_points=None):
    return fake_distribution(tmp_path / "site", "plateflow-notch", EXAMPLE / "notch_package" / "plateflow_notch.py",
                             "plateflow_notch", entry_points or {"lab_notch": "plateflow_notch:Notch"})


def test_entry_point_block_filters_as_python_control_says(tmp_path):
    """The notch package's block, found through its entry point, against python-control's own
    bilinear discretisation (pre-warped at f0) of H(s) = (s^2 + w0^2) / (s^2 + w0/Q s + w0^2)."""
    import control

    env = _notch_env(tmp_path)
    t = np.arange(400) / 100
    u = np.sin(2 * math.pi * 10 * t) + 0.5 * np.sin(2 * math.pi * 1 * t) + 0.2
    csv = tmp_path / "in.csv"
    np.savetxt(csv, np.column_stack([t, u]), delimiter=",", header="t,u[0]", comments="")
    out = tmp_path / "out.csv"
    r = cli("run", EXAMPLE / "notch_filtered.yaml", "--inputs", csv, "--log", out, env=env)
    assert r.returncode == 0, r.stderr
    y = np.loadtxt(out, delimiter=",", skiprows=1)[:, 1]

    w0 = 2 * math.pi * 10
    H = control.sample_system(control.tf([1, 0, w0 ** 2], [1, w0 / 2, w0 ** 2]), 0.01, method="bilinear",
                              prewarp_frequency=w0)
    _, y_ref = control.forced_response(H, t, u)
    np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-9)
    late = slice(200, None)  # after the transient: the 10 Hz line is gone, 1 Hz and DC remain
    np.testing.assert_allclose(y[late], (0.5 * np.sin(2 * math.pi * t) + 0.2)[late], atol=0.08)


def test_entry_point_type_is_listed_with_its_package(tmp_path):
    r = cli("blocks", "lab_notch", env=_notch_env(tmp_path))
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == "lab_notch  [package plateflow-notch (lab_notch = plateflow_notch:Notch)]"


def test_entry_point_clashing_with_a_builtin_is_an_error_naming_both(tmp_path, write_graph):
    env = _notch_env(tmp_path, {"pid": "plateflow_notch:Notch"})
    r = cli("check", CONTROLLER, env=env)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert ("pid_x: block type pid: block type 'pid' registered twice: by plateflow and by "
            "package plateflow-notch (pid = plateflow_notch:Notch)") in r.stderr


def test_entry_point_that_registers_nothing(tmp_path, write_graph):
    """Whatever other plugins are installed (the notch package too): a graph of type ghost only."""
    env = fake_distribution(tmp_path / "site", "empty-blocks", "X = 1\n", "empty_blocks", {"ghost": "empty_blocks"})
    r = cli("check", write_graph("rate: 10\nblocks:\n  g: {type: ghost}\n"), env=env)
    assert r.returncode == 2 and "registers no block type 'ghost'" in r.stderr
    r = cli("blocks", "ghost", env=env)
    assert r.returncode == 2
    assert ("blocks ghost: package empty-blocks (ghost = empty_blocks) loaded, but it registers no block type 'ghost'"
            in r.stderr)


def test_a_users_graph_in_any_folder_includes_a_shipped_one(tmp_path, write_graph):
    """include: graphs/ball_on_plate_pid.yaml from a folder that has no graphs/: the package's copy."""
    g = write_graph("""
rate: 30
inputs: {X: {shape: [4], unit: [m, m, m/s, m/s]}, r: {shape: [4], unit: [m, m, m/s, m/s]}, q: {shape: [6], unit: rad}}
outputs: {q_target: {shape: [6], unit: rad}}
blocks:
  ctl: {include: graphs/ball_on_plate_pid.yaml, set: {kp: 1.2}}
connections: [X -> ctl.X, r -> ctl.r, q -> ctl.q, ctl.q_target -> q_target]
""")
    r = subprocess.run([sys.executable, "-m", "plateflow", "check", g.name, "--json"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    blocks = {b["name"]: b for b in json.loads(r.stdout)["blocks"]}
    assert blocks["ctl.pid_x"]["params"]["kp"] == 1.2 and blocks["ctl.pid_y"]["params"]["kp"] == 1.2


@pytest.mark.parametrize("name", ["load_graph", "Graph", "GraphError", "Block", "Port", "Param", "State", "register"])
def test_public_face(name):
    assert name in plateflow.__all__ and getattr(plateflow, name) is not None


def _block_file(path: Path, type_name: str, factor: float):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"import plateflow\n\n\n@plateflow.register({type_name!r})\nclass Scale(plateflow.Block):\n"
                    "    inputs = (plateflow.Port('u', (), '*'),)\n    outputs = (plateflow.Port('y', (), '*'),)\n\n"
                    f"    def output(self, u):\n        return {factor} * u\n")


def test_two_local_block_files_of_one_name_in_two_folders_both_load(tmp_path, write_graph):
    """imports: [a/blocks.py, b/blocks.py]: two modules, not one imported twice; the types of
    both run (2 * 3 = 6); one type name in both is an error naming both files."""
    _block_file(tmp_path / "a" / "blocks.py", "scale_a", 2.0)
    _block_file(tmp_path / "b" / "blocks.py", "scale_b", 3.0)
    g = write_graph("rate: 10\nimports: [a/blocks.py, b/blocks.py]\ninputs: {u: {unit: m}}\noutputs: {y: {unit: m}}\n"
                    "blocks:\n  x: {type: scale_a}\n  z: {type: scale_b}\nconnections: [u -> x.u, x.y -> z.u, z.y -> y]\n")
    csv = tmp_path / "in.csv"
    csv.write_text("t,u\n0,1.0\n0.1,2.0\n")
    out = tmp_path / "out.csv"
    r = cli("run", g, "--inputs", csv, "--log", out)
    assert r.returncode == 0, r.stderr
    assert np.loadtxt(out, delimiter=",", skiprows=1)[:, 1].tolist() == [6.0, 12.0]
    _block_file(tmp_path / "b" / "blocks.py", "scale_a", 3.0)
    r = cli("check", g)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "block type 'scale_a' registered twice: by file a/blocks.py and by file b/blocks.py" in r.stderr
