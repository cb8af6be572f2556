"""The wheel: only `plateflow` at the top of site-packages, the graphs and the URDF inside it,
and the README's main job run from it in a folder that is not the repository."""

import os
import shutil
import subprocess
import sys
import zipfile

import pytest
from conftest import ROOT, notched_loop


@pytest.fixture(scope="module")
def wheel_site(tmp_path_factory):
    """The wheel built from a copy of this checkout (so no stale build/ folder can leak into it,
    and none is left in the repository; no network: the backend is the installed setuptools),
    unpacked as pip would install it into site-packages."""
    out = tmp_path_factory.mktemp("wheel")
    src = out / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".*venv*", "build", "dist", "*.egg-info",
                                                             "__pycache__", ".pytest_cache"))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(out), str(src)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    (wheel,) = out.glob("plateflow-*.whl")
    site = out / "site"
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        z.extractall(site)
    return site, names


def test_only_plateflow_at_the_top(wheel_site):
    _, names = wheel_site
    top = {n.split("/")[0] for n in names}
    assert {t for t in top if not t.endswith(".dist-info")} == {"plateflow"}
    for data in ("plateflow/graphs/sim_closed_loop.yaml", "plateflow/graphs/ball_on_plate_pid.yaml",
                 "plateflow/graphs/examples/step_replay.csv", "plateflow/blocks/models/ur7e.urdf",
                 "plateflow/blocks/control/pid.py", "plateflow/runners/cli/__init__.py", "plateflow/runners/cli/run.py"):
        assert data in names
    assert not any(n.startswith(("plateflow/tests/", "plateflow/bench/")) for n in names)


def test_main_job_runs_from_the_wheel_in_another_folder(wheel_site, tmp_path):
    site, _ = wheel_site
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import plateflow; "
            "assert plateflow.__file__.startswith(sys.argv[1]), plateflow.__file__; "
            "from plateflow.loader import shipped; "
            "assert str(shipped('graphs/sim_closed_loop.yaml')).startswith(sys.argv[1]); "
            "from plateflow.runners.cli import main; "
            "sys.exit(main(['run', 'graphs/sim_closed_loop.yaml', '--duration', '3', '--plot', 'step.png']))")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", code, str(site)], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "sim_closed_loop: 4500 ticks, 3.000 s simulated" in r.stdout
    assert (tmp_path / "step.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_package_list_is_every_package_folder_of_the_tree():
    """pyproject's explicit list against the tree: each mapped folder and every folder under it
    with an __init__.py (a new sub-package missing from the list would be missing from the wheel)."""
    import tomllib

    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(tool["packages"])
    found = set()
    for name, folder in tool["package-dir"].items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            found.add(".".join([name, *rel.parts]))
    assert found <= listed, f"missing from pyproject.toml's packages: {sorted(found - listed)}"
    assert listed - found == {"plateflow.graphs.examples"}  # a folder of data files, no code
    assert not (ROOT / "graphs" / "examples" / "__init__.py").exists() and any((ROOT / "graphs" / "examples").glob("*.csv"))


def test_every_command_runs_from_the_wheel_in_another_folder(wheel_site, tmp_path):
    """check, run with an MCAP log, analyze, sweep, a two-run study and a two-trial tune, with
    only the wheel's plateflow importable (PYTHONPATH, which the study's worker processes
    inherit too), from a folder that is not the repository, with a study file of the user's own."""
    import json

    site, _ = wheel_site
    (tmp_path / "my.study.yaml").write_text("""
graph: graphs/sim_closed_loop.yaml
scenarios: {step: {reference.kind: step, reference.amplitude: 0.05, duration: 1}}
vary: {ctl.kp: {values: [1.2, 1.5]}}
metrics: [overshoot_pct]
""")
    (tmp_path / "my.tune.yaml").write_text("""
graph: graphs/sim_closed_loop.yaml
scenarios: {step: {reference.kind: step, reference.amplitude: 0.05, duration: 1}}
metrics: [overshoot_pct]
tune:
  params: {ctl.kp: [1.0, 1.6]}
  objective: {metric: overshoot_pct, scenario: step}
  constraints: {on_plate: always}
  trials: 2
""")
    env = {**{k: v for k, v in os.environ.items() if k != "PYTHONPATH"}, "PYTHONPATH": str(site)}

    def plateflow(*args):
        r = subprocess.run([sys.executable, "-m", "plateflow", *args], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"plateflow {' '.join(args)}:\n{r.stdout}\n{r.stderr}"
        return r.stdout

    where = subprocess.run(
        [sys.executable, "-c", "import plateflow; print(plateflow.__file__)"], cwd=tmp_path, env=env,
        capture_output=True, text=True).stdout
    assert where.startswith(str(site))
    assert "sim_closed_loop" in plateflow("check", "graphs/sim_closed_loop.yaml")
    plateflow("run", "graphs/sim_closed_loop.yaml", "--duration", "1", "--log", "run.mcap")
    assert (tmp_path / "run.mcap").stat().st_size > 0
    assert "phase margin" in plateflow("analyze", "graphs/sim_closed_loop.yaml", "--open-at", "ctl.pid_x.u").lower()
    plateflow("sweep", "graphs/sim_closed_loop.yaml", "--inject", "ctl.pid_x.u", "--freqs", "1", "--periods", "2")
    study = plateflow("study", "my.study.yaml", "--workers", "1", "--no-dashboard")
    assert "2 runs" in study
    plateflow("tune", "my.tune.yaml", "--workers", "1", "--no-dashboard", "--out", "tuned.yaml")
    # the blocks guide's notch, in copies of the wheel's own controller and loop
    loop = notched_loop(site / "plateflow" / "graphs", tmp_path)
    assert "ctl.notch" in plateflow("check", loop.name)
    plateflow("run", loop.name, "--duration", "1", "--set", "reference.kind=step")
    assert set(json.loads(json.dumps(__import__("yaml").safe_load((tmp_path / "tuned.yaml").read_text())))) == {"ctl.kp"}


def test_a_clone_named_plateflow_imported_from_its_parent_folder_says_why(tmp_path):
    """The repository as a folder named plateflow (here: a link to this checkout), `import
    plateflow` from the folder above: one ImportError that says what happened."""
    (tmp_path / "plateflow").symlink_to(ROOT, target_is_directory=True)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", "import plateflow"], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines()[-1].startswith(
        f"ImportError: 'import plateflow' found the repository folder {tmp_path / 'plateflow'} (a clone named plateflow")
