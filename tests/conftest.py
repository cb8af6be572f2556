import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))

# DDS in tests: loopback only (no multicast, no other interface), and a domain of this process's
# own so that concurrent runs on one machine, and the workers of one run (pytest -n), do not hear
# each other. Subprocesses inherit both. A caller's ROS_DOMAIN_ID stands; otherwise the first
# domain from 100 to 199 that no other test process holds is taken, held by a lock on a file for
# as long as this process lives (PLATEFLOW_TEST_DOMAIN marks it as taken here: a pytest-xdist
# worker, which inherits it from the controller, takes one of its own).
os.environ["CYCLONEDDS_URI"] = (Path(__file__).parent / "cyclonedds-loopback.xml").as_uri()


def _free_domain() -> tuple[int, object]:
    import fcntl
    import tempfile

    for domain in range(100, 200):
        f = open(Path(tempfile.gettempdir()) / f"plateflow-tests-dds-domain-{domain}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return domain, f
        except OSError:
            f.close()
    raise RuntimeError("every DDS domain from 100 to 199 is taken by another test run")


if "ROS_DOMAIN_ID" not in os.environ or os.environ["ROS_DOMAIN_ID"] == os.environ.get("PLATEFLOW_TEST_DOMAIN"):
    _domain, _domain_lock = _free_domain()  # the lock is released when the process ends
    os.environ["ROS_DOMAIN_ID"] = os.environ["PLATEFLOW_TEST_DOMAIN"] = str(_domain)

Q_HOME = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, 0.0])
CONTROLLER = ROOT / "graphs" / "ball_on_plate_pid.yaml"  # SPEC's pipeline: the wrist IK
POSE_CONTROLLER = ROOT / "graphs" / "ball_on_plate_pose.yaml"  # the shipped loops' controller: the plate-pose IK


@pytest.fixture
def write_graph(tmp_path):
    """Write a YAML graph text to a file and return its path."""

    def write(text: str, name: str = "g.yaml") -> Path:
        p = tmp_path / name
        p.write_text(text)
        return p

    return write


def make_block(type_name: str, name: str = "b", dt: float = 0.1, **params):
    """A block made by hand as a compiled graph makes it: built, configured, reset."""
    from plateflow.registry import block_class

    b = block_class(type_name)(name, dt, **params)
    b.configure()
    return b


@pytest.fixture
def procs():
    """The processes a test starts (objects with a Popen `p`): whatever happened, none outlives it."""
    started = []
    yield started
    for p in started:
        if p.p.poll() is None:
            p.p.kill()
            p.p.wait(timeout=10)


# the README and every page of the documentation site: their examples are run by the tests
DOC_FILES = [ROOT / "README.md"] + sorted((ROOT / "docs").rglob("*.md"))


def doc_text() -> str:
    return "\n".join(f.read_text() for f in DOC_FILES)


@pytest.fixture(scope="module")
def robot_kernels():
    """The robot graph's kernels compiled before a module's robot sessions, as the README's
    set-up does once after an install (plateflow check graphs/robot_ros2.yaml --compile): a
    session's runner then loads them, instead of starting in Python beside a background compile
    (tests/test_robot_faults_e2e.py tests that start, on a cache of its own)."""
    import subprocess

    r = subprocess.run([sys.executable, "-m", "plateflow", "check", str(ROOT / "graphs" / "robot_ros2.yaml"), "--compile"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr


def notched_loop(graphs: Path, folder: Path) -> Path:
    """The blocks guide's notch example made as it says: its YAML line under the controller's
    blocks, the low-pass -> integrator wire made two through it, in copies (in `folder`) of the
    controller and of the closed loop from `graphs` (a clone's or an installed wheel's)."""
    import re

    guide = (ROOT / "docs" / "guides" / "blocks.md").read_text()
    line = re.search(r"```yaml\n(  notch: .*?)\n```", guide, re.S).group(1)
    pose = (graphs / "ball_on_plate_pose.yaml").read_text()
    pose = pose.replace("  - lowpass.y -> integrator.dq", "  - lowpass.y -> notch.u\n  - notch.y -> integrator.dq")
    pose = pose.replace("\n  integrator: ", f"\n{line}\n  integrator: ", 1)
    (folder / "pose.yaml").write_text(pose)
    loop = folder / "loop.yaml"
    loop.write_text((graphs / "sim_closed_loop.yaml").read_text().replace("include: ball_on_plate_pose.yaml",
                                                                           "include: pose.yaml"))
    return loop
