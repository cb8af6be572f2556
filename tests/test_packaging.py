"""The wheel: only `plateflow` at the top of site-packages, the graphs and the URDF inside it,
and the README's main job run from it in a folder that is not the repository."""

import os
import shutil
import subprocess
import sys
import zipfile

import pytest
from conftest import ROOT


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
                 "plateflow/blocks/control/pid.py", "plateflow/runners/cli.py"):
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
