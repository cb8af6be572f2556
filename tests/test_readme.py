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
    (block types, the Python API, the CLI) current and without a warning."""
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")], cwd=ROOT,
                       capture_output=True, text=True, timeout=300, env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    blocks = (tmp_path / "site" / "reference" / "blocks" / "index.html").read_text()
    assert "safety_gate" in blocks and "max_jerk" in blocks and "rad/s^3" in blocks
    assert "plateflow run" in (tmp_path / "site" / "reference" / "cli" / "index.html").read_text()
    assert "(&#39;m&#39;" not in blocks and "('m'" not in blocks  # a port's units per element, not a Python tuple
    assert "m, m, m/s, m/s" in blocks
    assert not (tmp_path / "site" / "hooks.py").exists()  # the build's hook is not published


def test_the_reference_pages_in_the_repository_are_what_the_code_gives_and_a_stale_one_fails_the_build(tmp_path):
    """docs/reference/*.md are kept in the repository (the index's links work on GitHub too) and
    equal what runners.docs.reference_pages generates now; a copy of docs/ with one page edited fails
    `mkdocs build` with a line naming the page and the command that writes it again."""
    import shutil

    from plateflow.runners.docs.reference_pages import stale

    assert stale(ROOT / "docs" / "reference") == []
    for page in ("blocks.md", "api.md", "cli.md"):
        assert f"reference/{page}" in (ROOT / "docs" / "index.md").read_text()
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    shutil.copy(ROOT / "mkdocs.yml", tmp_path / "mkdocs.yml")
    cli = tmp_path / "docs" / "reference" / "cli.md"
    cli.write_text(cli.read_text().replace("plateflow run", "plateflow rnu", 1))
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300, env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})
    assert r.returncode != 0 and "docs/reference/cli.md: not what the code gives now" in r.stderr, r.stderr[-2000:]
    assert "python -m plateflow.runners.docs.reference_pages" in r.stderr


def test_a_snippet_pose_marked_home_is_the_home_pose():
    """A pose written in a snippet with `# home` is q_home (the plate level, ball side up), not
    a pose that only looks like it (wrist_2 at -pi/2 turns the plate face down)."""
    import numpy as np
    from conftest import Q_HOME

    poses = [m for _, code in SNIPPETS for m in re.findall(r"q = (\[[^\]]*\])\s*# home", code)]
    assert poses, "the README's snippet marks its pose # home"
    for pose in poses:
        np.testing.assert_array_equal(np.array(eval(pose)), Q_HOME)


def test_the_first_graph_page_runs_as_written_from_another_folder(tmp_path):
    """docs/first-graph.md in its own order, from an empty folder: its commands, and its edits
    made as it says (the ctl line replaced, the block line added under blocks:, the one wire made
    two). The gain reaches the controller (kp 1.0 in the file gives the margins that
    --set ctl.kp=1.0 gives), the new block runs, and analyze prints the margins."""
    import shlex

    page = (ROOT / "docs" / "first-graph.md").read_text()
    commands = [line.strip() for line in page.splitlines() if line.startswith("    ") and line.strip()]
    yaml_blocks = re.findall(r"```yaml\n(.*?)```", page, re.S)
    ctl_line, block_line, wires = yaml_blocks[0].rstrip("\n"), yaml_blocks[1].rstrip("\n"), yaml_blocks[2]

    def sh(line):
        r = subprocess.run(line if line.startswith("cp ") else [sys.executable, "-m", "plateflow", *shlex.split(line)[1:]],
                           shell=line.startswith("cp "), cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0 and "Traceback" not in r.stderr, f"{line}\n{r.stdout}\n{r.stderr}"
        return r.stdout

    out = {}
    for line in commands:
        if line == "plateflow run my_loop.yaml":  # the page's edits come before this line
            f = tmp_path / "my_loop.yaml"
            text = f.read_text()
            old_ctl = next(s for s in text.splitlines() if s.startswith("  ctl:"))
            text = text.replace(old_ctl, ctl_line).replace("\nconnections:\n", f"\n{block_line}\n\nconnections:\n", 1)
            assert "  - reference.r -> ctl.r\n" in text
            f.write_text(text.replace("  - reference.r -> ctl.r\n", wires, 1))
        out[line] = sh(line)
    assert (tmp_path / "step.png").stat().st_size > 0
    assert "smooth" in out["plateflow check my_loop.yaml"]
    margins = out["plateflow analyze my_loop.yaml --open-at ctl.pid_x.u"]
    assert "phase margin" in margins.lower()
    cli = subprocess.run([sys.executable, "-m", "plateflow", "analyze", "graphs/sim_closed_loop.yaml", "--open-at",
                          "ctl.pid_x.u", "--set", "ctl.kp=1.0"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    pm = lambda s: re.search(r"phase margin\s+([\d.]+)", s, re.I).group(1)  # noqa: E731
    assert pm(margins) == pm(cli.stdout)
    # the step through the low-pass: a slower rise than the shipped loop's, as the page says
    assert out["plateflow run my_loop.yaml"] != out["plateflow run my_loop.yaml --set ctl.kp=1.0"]
