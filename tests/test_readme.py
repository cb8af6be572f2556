"""Every Python snippet in the README and in the documentation runs as written, from the
repository's folder; the documentation site builds with warnings as errors."""

import re
import subprocess
import sys

import pytest
from conftest import DOC_FILES, ROOT

SNIPPETS = [(f.relative_to(ROOT), code) for f in DOC_FILES for code in re.findall(r"```python\n(.*?)```", f.read_text(), re.S)]


def test_the_docs_have_snippets():
    assert len(SNIPPETS) >= 3 and any(str(f) == "README.md" for f, _ in SNIPPETS)


@pytest.mark.parametrize("code", [c for _, c in SNIPPETS], ids=[f"{f}:{i}" for i, (f, _) in enumerate(SNIPPETS)])
def test_snippet_runs(code):
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_the_documentation_site_builds_strictly(tmp_path):
    """mkdocs build --strict: every page in the nav, every link resolves, the reference pages
    (block types, the Python API, the CLI) generated from the code without a warning."""
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")], cwd=ROOT,
                       capture_output=True, text=True, timeout=300, env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    blocks = (tmp_path / "site" / "reference" / "blocks" / "index.html").read_text()
    assert "safety_gate" in blocks and "max_jerk" in blocks and "rad/s^3" in blocks
    assert "plateflow run" in (tmp_path / "site" / "reference" / "cli" / "index.html").read_text()
    assert "(&#39;m&#39;" not in blocks and "('m'" not in blocks  # a port's units per element, not a Python tuple
    assert "m, m, m/s, m/s" in blocks
    assert not (tmp_path / "site" / "hooks.py").exists()  # the build's hook is not published


def test_a_snippet_pose_marked_home_is_the_home_pose():
    """A pose written in a snippet with `# home` is q_home (the plate level, ball side up), not
    a pose that only looks like it (wrist_2 at -pi/2 turns the plate face down)."""
    import numpy as np
    from conftest import Q_HOME

    poses = [m for _, code in SNIPPETS for m in re.findall(r"q = (\[[^\]]*\])\s*# home", code)]
    assert poses, "the README's snippet marks its pose # home"
    for pose in poses:
        np.testing.assert_array_equal(np.array(eval(pose)), Q_HOME)
