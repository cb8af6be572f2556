"""Studies on a 2-worker Dask LocalCluster: the same metrics as the runs one by one, failures as
rows, a worker killed mid-study, Ctrl-C and a rerun; the study file's checks and its sampling."""

import json
import math
import os
import signal

import numpy as np
import pytest
from conftest import ROOT

from plateflow.runners.ballplate.scenario import simulate
from plateflow.runners.study.engine import client_for, close, run_study
from plateflow.runners.study.spec import StudyError, load_study
from plateflow.runners.study.store import Store

SIM = ROOT / "graphs" / "sim_closed_loop.yaml"


def study_file(tmp_path, body: str, name="s.yaml"):
    p = tmp_path / name
    p.write_text(f"graph: {SIM}\n" + body)
    return p


TINY = """
scenarios:
  step: {reference.kind: step, duration: 1.5}
  circle: {reference.kind: circle, reference.amplitude: 0.05, reference.period: 1.0, duration: 1.5}
vary:
  camera.latency: {values: [0.033, 0.066]}
  ball.inertia: {choice: [solid, shell]}
seeds: 2
batch: 3
metrics: [settling_s, overshoot_pct, rms_error_m, max_tilt_rad]
"""


@pytest.fixture(scope="module")
def client():
    c = client_for(None, 2, dashboard=False)
    yield c
    close(c)


def rows_of(out):
    t = Store(out).runs()
    return [] if t is None else t.to_pylist()


def test_a_study_gives_exactly_the_metrics_of_the_runs_one_by_one(tmp_path, client):
    study = load_study(study_file(tmp_path, TINY))
    res = run_study(study, tmp_path / "out", client, progress=False)
    assert res.runs == study.runs == 4 * 2 * 2 and not res.interrupted
    rows = rows_of(tmp_path / "out")
    assert len(rows) == 16 and len({(r["cell"], r["scenario"], r["seed"]) for r in rows}) == 16
    for r in rows:
        sc = next(s for s in study.scenarios if s.name == r["scenario"])
        over = {**sc.overrides, "camera.latency": r["camera.latency"], "ball.inertia": r["ball.inertia"],
                "camera.seed": r["seed"]}
        want = simulate(SIM, sc.duration, over)[1].scores()  # what `plateflow run --seed S --set ...` prints
        assert r["status"] == "ok"
        for m in study.metrics:
            w = want.get(m, math.nan)
            if m == "settling_s" and m in want and math.isnan(w):
                w = math.inf  # a step that never settled: the study's row says so with inf
            assert (math.isnan(w) and math.isnan(r[m])) or r[m] == w, (r, m, w)
    # the seeds differ (the noise is the seed's) and the cells differ (the study varied something)
    steps = {(r["cell"], r["seed"]): (r["overshoot_pct"], r["max_tilt_rad"]) for r in rows if r["scenario"] == "step"}
    assert len(set(steps.values())) == len(steps)


def test_a_failing_run_is_a_row_with_its_status(tmp_path, client):
    """A run that fails on the worker is a row with its reason (check=False: the client's check
    would have refused the -1 before any run, as the next test shows)."""
    study = load_study(study_file(tmp_path, """
scenarios: {step: {reference.kind: step, duration: 3}}
vary:
  ball.x0: {values: [[0, 0, 0, 0], [0.12, 0, 0.5, 0]]}   # 3 cm from the edge at 0.5 m/s outward: it leaves
  camera.noise: {values: [0.001, -1.0]}                  # -1: the graph refuses it
seeds: 1
"""), check=False)
    from plateflow.runners.study.provenance import graph_files

    study.files = graph_files(study.graph)
    run_study(study, tmp_path / "out", client, progress=False)
    by = {(r["ball.x0"][0], r["camera.noise"]): r for r in rows_of(tmp_path / "out")}
    assert by[(0, 0.001)]["status"] == "ok"
    assert by[(0.12, 0.001)]["status"].startswith("left the plate at ")
    t = float(by[(0.12, 0.001)]["status"].split()[-2])
    assert 0 < t < 0.1  # 3 cm at 0.5 m/s, less what the controller and the tilt take off
    for x in (0, 0.12):
        status = by[(x, -1.0)]["status"]
        assert status.startswith("error: ") and "camera.noise" in status and "-1" in status and "\n" not in status
        assert math.isnan(by[(x, -1.0)]["overshoot_pct"])


def test_ctrl_c_then_a_rerun_completes_the_study_with_nothing_lost_or_twice(tmp_path, client):
    study = load_study(study_file(tmp_path, TINY))
    out = tmp_path / "out"
    seen = []

    def interrupt(rows):
        seen.append(len(rows))
        if len(seen) == 2:
            raise KeyboardInterrupt

    first = run_study(study, out, client, progress=False, after_batch=interrupt)
    assert first.interrupted and 0 < len(rows_of(out)) < study.runs
    kept = len(rows_of(out))
    second = run_study(study, out, client, progress=False)
    assert not second.interrupted and second.skipped == kept and second.runs == study.runs - kept
    keys = [(r["cell"], r["scenario"], r["seed"]) for r in rows_of(out)]
    assert len(keys) == len(set(keys)) == study.runs
    assert not list((out / "runs").glob("*.tmp"))


def test_a_worker_killed_mid_study_loses_no_row_and_duplicates_none(tmp_path):
    study = load_study(study_file(tmp_path, TINY.replace("seeds: 2", "seeds: 3").replace("batch: 3", "batch: 1")))
    c = client_for(None, 2, dashboard=False)
    try:
        pids = list(c.run(os.getpid).values())
        killed = []

        def kill_one(rows):
            if not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        res = run_study(study, tmp_path / "out", c, progress=False, after_batch=kill_one)
    finally:
        close(c)
    assert killed and not res.interrupted
    keys = [(r["cell"], r["scenario"], r["seed"]) for r in rows_of(tmp_path / "out")]
    assert len(keys) == len(set(keys)) == study.runs == 4 * 2 * 3


def test_margins_once_per_parameter_set(tmp_path, client):
    study = load_study(study_file(tmp_path, """
scenarios: {step: {reference.kind: step, duration: 1}}
vary: {ctl.kd: {values: [0.5, 0.9]}}
seeds: 2
margins: {open_at: ctl.pid_x.u}
"""))
    res = run_study(study, tmp_path / "out", client, progress=False)
    assert res.analysed == 2
    m = {json.loads(r["cell"])["ctl.kd"]: r for r in Store(tmp_path / "out").margins().to_pylist()}
    assert set(m) == {0.5, 0.9} and all(r["analysis"] == "ok" for r in m.values())
    assert m[0.9]["phase_margin_deg"] > m[0.5]["phase_margin_deg"]  # more derivative, more phase
    assert run_study(study, tmp_path / "out", client, progress=False).analysed == 0  # not again on a rerun


def test_grid_random_and_latin_hypercube_sampling(tmp_path):
    grid = load_study(study_file(tmp_path, """
vary:
  a.x: {range: [0, 1], count: 3}
  b.y: {values: [1, 2]}
  c.z: {choice: [p, q]}
"""), check=False)
    assert len(grid.cells) == 12 and sorted({c["a.x"] for c in grid.cells}) == [0.0, 0.5, 1.0]
    lhs = load_study(study_file(tmp_path, """
vary:
  k.p: {uniform: [1.0, 2.0]}
  k.d: {loguniform: [0.01, 1.0]}
  k.n: {normal: [5.0, 0.5]}
sampling: lhs
samples: 50
seed: 7
""", "lhs.yaml"), check=False)
    p = np.array([c["k.p"] for c in lhs.cells])
    assert len(lhs.cells) == 50 and sorted(np.floor((p - 1.0) * 50).astype(int)) == list(range(50))  # one per stratum
    d = np.array([c["k.d"] for c in lhs.cells])
    assert sorted(np.floor((np.log10(d) + 2) / 2 * 50).astype(int)) == list(range(50))
    n = np.array([c["k.n"] for c in lhs.cells])
    assert abs(n.mean() - 5.0) < 0.1 and 0.4 < n.std() < 0.6
    assert load_study(tmp_path / "lhs.yaml", check=False).cells == lhs.cells  # the same file, the same cells
    # lists drawn from: random sampling draws every entry; LHS each equally often (50 strata over 5 entries)
    for sampling, equal in (("random", False), ("lhs", True)):
        drawn = load_study(study_file(tmp_path, f"""
vary:
  k.v: {{values: [1, 2, 3, 4, 5]}}
  k.c: {{choice: [a, b, c, d, e]}}
sampling: {sampling}
samples: 50
""", f"{sampling}.yaml"), check=False).cells
        for label, entries in (("k.v", [1.0, 2.0, 3.0, 4.0, 5.0]), ("k.c", list("abcde"))):
            counts = [sum(c[label] == e for c in drawn) for e in entries]
            assert min(counts) >= 1 and sum(counts) == 50
            assert counts == [10] * 5 if equal else max(counts) < 25

@pytest.mark.parametrize("body, message", [
    ("vary: {a.b: {values: []}}", "vary.a.b.values: expected a non-empty list"),
    ("vary: {a.b: {uniform: [2, 1]}}", "vary.a.b.uniform: expected [low, high] with low < high"),
    ("vary: {a.b: {uniform: [1, 2]}}", "vary.a.b: a continuous distribution needs sampling: random or lhs"),
    ("vary: {a.b: {range: [0, 1]}}", "vary.a.b.count: a range needs a count"),
    ("vary: {a.b: {gauss: [0, 1]}}", "vary.a.b: expected one of values, range"),
    ("seeds: 0", "seeds: expected a whole number 1 to 10000"),
    ("metrics: [speed]", "metrics: ['speed']: expected a list of"),
    ("margins: {}", "margins: expected {open_at: SIGNAL}"),
    ("scenarios: {s: {duration: -1}}", "scenarios.s.duration: expected 0 < s <= 3600"),
    ("colour: red", "colour: unknown key"),
    ("vary: {a.x: {range: [0, 1], count: 400}, b.y: {range: [0, 1], count: 400}}", "more than 100000"),
])
def test_a_wrong_study_file_names_the_key(tmp_path, body, message):
    with pytest.raises(StudyError) as e:
        load_study(study_file(tmp_path, body + "\n"))
    assert message in str(e.value) and str(tmp_path) in str(e.value)


def test_the_shipped_studies_load():
    for path in (ROOT / "studies").glob("*.yaml"):
        s = load_study(path)
        assert s.runs > 0 and s.cells


def test_a_trial_is_judged_by_its_worst_run_and_its_worst_margins(tmp_path):
    from plateflow.runners.study.tune import evaluate, load_tuning

    study = load_study(study_file(tmp_path, """
scenarios: {circle: {reference.kind: circle}, step: {reference.kind: step}}
margins: {open_at: ctl.pid_x.u}
"""))
    tuning = load_tuning(study, {"params": {"ctl.kp": [0.5, 2]}, "objective": {"metric": "rms_error_m", "scenario": "circle"},
                                 "constraints": {"phase_margin_deg": ">= 45", "overshoot_pct": "<= 10", "on_plate": "always"}})
    nan = math.nan
    rows = [{"scenario": "circle", "status": "ok", "rms_error_m": 0.003, "overshoot_pct": nan},
            {"scenario": "circle", "status": "ok", "rms_error_m": 0.005, "overshoot_pct": nan},
            {"scenario": "step", "status": "ok", "rms_error_m": nan, "overshoot_pct": 12.0}]
    res = evaluate(rows, [{"phase_margin_deg": 50.0}, {"phase_margin_deg": 41.0}], tuning)
    assert res["objective"] == 0.005  # the worst circle
    assert res["violations"] == {"phase_margin_deg": 4.0, "overshoot_pct": 2.0, "on_plate": 0.0}
    rows[1]["status"] = "left the plate at 3.000 s"
    res = evaluate(rows, [{"phase_margin_deg": 50.0}, {"phase_margin_deg": 46.0}], tuning)
    assert res["objective"] == math.inf and res["violations"]["on_plate"] == 1.0
    assert res["violations"]["phase_margin_deg"] == -1.0  # feasible: 1 deg to spare


def test_tune_finds_feasible_gains_and_writes_an_overrides_file_run_accepts(tmp_path, capsys):
    from plateflow.runners.cli import main

    f = study_file(tmp_path, """
scenarios: {circle: {reference.kind: circle, reference.amplitude: 0.05, reference.period: 2.0, duration: 2}}
margins: {open_at: ctl.pid_x.u}
tune:
  params: {ctl.kp: [1.0, 1.6], ctl.kd: [0.6, 0.9]}
  objective: {metric: rms_error_m, scenario: circle}
  constraints: {phase_margin_deg: ">= 30", on_plate: always}
  trials: 3
""")
    out = tmp_path / "tuned.yaml"
    assert main(["tune", str(f), "--workers", "2", "--no-dashboard", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.count("trial ") >= 3 and "defaults" in text and "tuned" in text and f"overrides: {out}" in text
    import yaml

    values = yaml.safe_load(out.read_text())
    assert set(values) == {"ctl.kp", "ctl.kd"} and 1.0 <= values["ctl.kp"] <= 1.6 and 0.6 <= values["ctl.kd"] <= 0.9
    assert main(["check", str(SIM), "--set-file", str(out), "--json"]) == 0
    resolved = json.loads(capsys.readouterr().out)
    assert json.dumps(resolved).count(repr(values["ctl.kp"])) >= 2  # both axes' PIDs took it


def test_an_infeasible_trial_names_the_constraints_it_breaks():
    """violated() over evaluate()'s figures: each broken constraint with its worst value and bound."""
    from plateflow.runners.study.tune import Tuning, evaluate, violated

    tuning = Tuning(params={"ctl.kp": ("uniform", 1.0, 2.0)}, metric="rms_error_m", scenario="circle",
                    constraints={"phase_margin_deg": (">=", 45.0), "overshoot_pct": ("<=", 10.0), "on_plate": ("always", 0)},
                    trials=1, parallel=None)
    rows = [{"scenario": "circle", "status": "ok", "rms_error_m": 0.003, "overshoot_pct": math.nan},
            {"scenario": "step", "status": "left the plate at 3.000 s", "rms_error_m": math.nan, "overshoot_pct": 12.5}]
    res = evaluate(rows, [{"phase_margin_deg": 13.2}, {"phase_margin_deg": 50.0}], tuning)
    assert violated(res, tuning) == ["phase_margin_deg 13.2 (must be >= 45)", "overshoot_pct 12.5 (must be <= 10)",
                                     "on_plate: the ball left the plate in 1 of 2 runs"]
    rows[1].update(status="ok", overshoot_pct=4.0)
    res = evaluate(rows, [{"phase_margin_deg": 50.0}], tuning)
    assert violated(res, tuning) == []
    res = evaluate(rows[:1], [{"phase_margin_deg": 50.0}], tuning)  # no step run: no overshoot to judge
    assert violated(res, tuning) == ["overshoot_pct not computed in every run (must be <= 10)"]


def test_tune_says_when_the_defaults_are_infeasible(tmp_path, capsys):
    """The wrist-only loop on the rig's plant, its defaults (kp 0.5, kd 0.4: PM 56.16 deg) under a
    60 deg constraint that lower gains meet: the defaults are named infeasible, with the
    constraint, not compared as a worse objective."""
    from plateflow.runners.cli import main

    f = tmp_path / "s.yaml"
    f.write_text(f"graph: {ROOT / 'graphs' / 'sim_closed_loop_seed.yaml'}\n" + """
scenarios: {circle: {reference.kind: circle, reference.amplitude: 0.05, reference.period: 2.0, duration: 2}}
margins: {open_at: ctl.pid_x.u}
tune:
  params: {ctl.kp: [0.25, 0.32], ctl.kd: [0.38, 0.42]}
  objective: {metric: rms_error_m, scenario: circle}
  constraints: {phase_margin_deg: ">= 60", on_plate: always}
  trials: 2
""")
    assert main(["tune", str(f), "--workers", "1", "--no-dashboard", "--out", str(tmp_path / "t.yaml")]) == 0
    text = capsys.readouterr().out
    assert "the defaults are infeasible on this set: phase_margin_deg 56.16 (must be >= 60)" in text
    assert "does not beat" not in text


def test_a_study_logs_each_run_as_the_run_command_would(tmp_path, client):
    from plateflow.runners.cli import main
    from plateflow.runners.recordings.readback import read_log

    study = load_study(study_file(tmp_path, """
scenarios: {step: {reference.kind: step, duration: 1}}
vary: {camera.latency: {values: [0.033, 0.066]}}
seeds: 2
log: {signals: [X_true, u=ctl.pid_x.u], rate: 100}
"""))
    run_study(study, tmp_path / "out", client, progress=False)
    logs = sorted((tmp_path / "out" / "logs" / "step").glob("*.mcap"))
    assert len(logs) == 4
    for cell in study.cells:
        import hashlib

        name = hashlib.sha1(study.key(cell).encode()).hexdigest()[:12]
        for seed in (0, 1):
            mcap = read_log(tmp_path / "out" / "logs" / "step" / f"{name}-seed{seed}.mcap")
            csv = tmp_path / f"{name}-{seed}.csv"
            assert main(["run", str(SIM), "--duration", "1", "--set", "reference.kind=step", "--set",
                         f"camera.latency={cell['camera.latency']}", "--seed", str(seed), "--log", str(csv),
                         "--signals", "X_true,u=ctl.pid_x.u", "--log-rate", "100"]) == 0
            want = read_log(csv)
            np.testing.assert_allclose(mcap.t, want.t, atol=1e-9, rtol=0)
            np.testing.assert_array_equal(mcap.signals["X_true"], want.signals["X_true"])
            np.testing.assert_array_equal(mcap.signals["u"], want.signals["u"])


def test_ctrl_c_at_the_terminal_stops_the_study_cleanly_and_a_rerun_finishes_it(tmp_path):
    """SIGINT to the whole process group, as a terminal sends it: the client stops, the workers
    (which ignore it) are closed by the client, exit status 130, no traceback; the rerun does the rest."""
    import subprocess
    import sys
    import time

    f = study_file(tmp_path, TINY.replace("seeds: 2", "seeds: 6").replace("batch: 3", "batch: 2"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "plateflow", "study", str(f), "--workers", "2", "--no-dashboard", "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    end = time.monotonic() + 120
    while not list((out / "runs").glob("*.parquet")) and time.monotonic() < end and p.poll() is None:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    text, _ = p.communicate(timeout=120)
    study = load_study(f)
    kept = len(rows_of(out))
    if p.returncode == 0:  # the study won the race and finished first: nothing to interrupt
        assert kept == study.runs
        return
    # the signal may land mid-study (the usual case) or after the last batch, during the summary:
    # either way the status is 130, no traceback, and nothing finished is lost
    assert p.returncode == 130 and "interrupted" in text and "Traceback" not in text, text
    assert 0 < kept <= study.runs
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and (f"{kept} already in" in again.stdout or kept == study.runs)
    keys = [(r["cell"], r["scenario"], r["seed"]) for r in rows_of(out)]
    assert len(keys) == len(set(keys)) == study.runs


def test_the_embedded_clusters_workers_wake_rarely(client):
    """A run shares its worker's GIL with the worker's event loop: the embedded cluster's workers get
    the quiet settings (engine.client_for) in their own processes, not only in the client's."""
    import dask

    got = list(client.run(lambda: [dask.config.get(k) for k in (
        "distributed.admin.tick.interval", "distributed.worker.memory.monitor-interval",
        "distributed.admin.system-monitor.interval", "distributed.admin.system-monitor.disk",
        "distributed.worker.profile.enabled")] + [os.environ.get("MALLOC_TRIM_THRESHOLD_")]).values())
    assert got == [["1s", "1s", "5s", False, False, None]] * 2


# --- integrity: provenance, validation up front, failures, workers elsewhere, Monte Carlo ----------
def run_cli(*args, cwd=None, timeout=300):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "plateflow", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def test_an_edited_study_reruns_exactly_the_changed_rows_and_says_why(tmp_path, client):
    """Step amplitude 0.10 -> 0.05 and 2 -> 3 s: the rows are the fresh run's (1.89 %, 4.82 deg
    as plateflow run gives them), not the stored ones; then a graph edit, a new metric and a
    failed row, each redone with its reason."""
    import shutil

    from plateflow.runners.study import report

    shutil.copy(ROOT / "graphs" / "ball_on_plate_pose.yaml", tmp_path / "ctl.yaml")
    (tmp_path / "loop.yaml").write_text(SIM.read_text().replace("include: ball_on_plate_pose.yaml", "include: ctl.yaml"))
    body = """graph: loop.yaml
scenarios: {step: {reference.kind: step, reference.amplitude: 0.10, duration: 2}}
vary: {camera.dropout: {values: [0, 0.2]}}
metrics: [overshoot_pct, max_tilt_rad]
"""
    f = tmp_path / "s.yaml"
    f.write_text(body)
    out = tmp_path / "out"
    first = run_study(load_study(f), out, client, progress=False)
    assert first.runs == 2 and first.why == {}
    f.write_text(body.replace("amplitude: 0.10, duration: 2", "amplitude: 0.05, duration: 3"))
    study = load_study(f)
    again = run_study(study, out, client, progress=False)
    assert again.runs == 2 and again.why == {"the scenario or the parameter values changed": 2}
    g, rec, _ = simulate(tmp_path / "loop.yaml", 3.0, {"reference.kind": "step", "reference.amplitude": 0.05,
                                                         "camera.dropout": 0.0})
    text = report.summary(study, out)
    assert f"{rec.scores()['overshoot_pct']:.3g}" in text and "2 stored rows of earlier inputs left out" in text
    assert run_study(study, out, client, progress=False).runs == 0  # nothing changed: nothing to do
    (tmp_path / "ctl.yaml").write_text((tmp_path / "ctl.yaml").read_text().replace("kd: 0.7", "kd: 0.71"))
    assert run_study(load_study(f), out, client, progress=False).why == {"the graph changed": 2}
    f.write_text(body.replace("amplitude: 0.10, duration: 2", "amplitude: 0.05, duration: 3")
                 .replace("[overshoot_pct, max_tilt_rad]", "[overshoot_pct, max_tilt_rad, steady_state_error_m]"))
    study = load_study(f)
    assert run_study(study, out, client, progress=False).why == {"the metric set changed": 2}
    assert "steady_state_error" in report.summary(study, out)  # the new metric, computed, no KeyError


def test_failed_rows_are_retried_and_a_failing_study_exits_non_zero(tmp_path):
    f = study_file(tmp_path, """
scenarios: {step: {reference.kind: step, duration: 1}}
vary: {ball.x0: {values: [[0.12, 0, 0.5, 0]]}}   # it leaves the plate
""")
    r = run_cli("study", f, "--workers", "1", "--no-dashboard", "--out", tmp_path / "out")
    assert r.returncode == 1 and "1 runs failed" in r.stderr and "1 x left the plate" in r.stdout
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("body, message", [
    ("vary: {ctl.kq: {values: [1.0, 2.0]}}\n", ":3: vary.ctl.kq: ctl.kq: unknown parameter"),
    ("scenarios: {step: {reference.knd: step}}\n", ":2: scenarios.step: reference.knd: unknown parameter"),
    ("vary: {camera.noise: {values: [0.001, -1.0]}}\n", ":3: vary.camera.noise: camera.noise: bad parameter"),
    ("vary: {camera.noise: {range: [0.002, 0.001], count: 3}}\n", ":3: vary.camera.noise.range: expected [low, high]"),
    ("vary: {camera.dropout: {values: [1.0, abc, -5]}}\n", ":3: vary.camera.dropout.values: mixed value types"),
    ("seeds: 2\nseeds: 3\n", ":4: seeds: duplicate key (first on line 3)"),
    ("metrics: [overshoot_pct, rms_eror_m]\n", ":3: metrics: ['rms_eror_m']"),
])
def test_a_bad_study_file_is_one_file_line_error_before_any_cluster(tmp_path, body, message):
    f = tmp_path / "s.yaml"
    f.write_text(f"graph: {SIM}\nscenarios: {{step: {{reference.kind: step, duration: 1}}}}\n" + body
                 if not body.startswith("scenarios") else f"graph: {SIM}\n" + body)
    import time

    t0 = time.monotonic()
    r = run_cli("study", f, "--workers", "1")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"{f}{message}" in r.stderr, r.stderr
    assert "dashboard" not in r.stderr and time.monotonic() - t0 < 20


@pytest.mark.parametrize("graph, message", [("nothere.yaml", "graph: nothere.yaml: cannot read"),
                                            (str(ROOT / "graphs" / "ball_on_plate_pid.yaml"), "not a ball-on-plate")])
def test_a_missing_graph_or_not_a_closed_loop_is_refused_up_front(tmp_path, graph, message):
    f = tmp_path / "s.yaml"
    f.write_text(f"graph: {graph}\nscenarios: {{step: {{duration: 1}}}}\n")
    with pytest.raises(StudyError, match=message):
        load_study(f)


def test_ints_and_floats_together_are_floats_in_the_store(tmp_path, client):
    """values: [0, 0.2] across batch files (one int cell, one float cell): one float column."""
    study = load_study(study_file(tmp_path, """
scenarios: {step: {reference.kind: step, duration: 0.5}}
vary: {camera.dropout: {values: [0, 0.2]}}
batch: 1
metrics: [max_tilt_rad]
"""))
    assert [c["camera.dropout"] for c in study.cells] == [0.0, 0.2] and all(isinstance(c["camera.dropout"], float)
                                                                           for c in study.cells)
    run_study(study, tmp_path / "out", client, progress=False)
    assert str(Store(tmp_path / "out").runs().schema.field("camera.dropout").type) == "double"


def test_a_task_that_kills_its_workers_every_time_is_an_error_row(tmp_path):
    """A block of the user's own that ends its process (os._exit) in the worker: Dask gives up
    after its allowed failures (KilledWorker); the study records the rows as errors and exits 1."""
    (tmp_path / "killer.py").write_text(
        "import os\nimport plateflow\n\n\n@plateflow.register('killer')\nclass Killer(plateflow.Block):\n"
        "    inputs = (plateflow.Port('u', (), '*'),)\n    outputs = (plateflow.Port('y', (), '*'),)\n\n"
        "    def output(self, u):\n        os._exit(7)\n")
    loop = SIM.read_text().replace("blocks:\n", "imports: [killer.py]\nblocks:\n  k: {type: killer}\n", 1)
    loop = loop.replace("connections:\n", "connections:\n  - ball.on_plate -> k.u\n", 1)
    (tmp_path / "loop.yaml").write_text(loop.replace("include: ball_on_plate_pose.yaml",
                                                     f"include: {ROOT / 'graphs' / 'ball_on_plate_pose.yaml'}"))
    (tmp_path / "s.yaml").write_text("graph: loop.yaml\nscenarios: {step: {reference.kind: step, duration: 0.2}}\n")
    r = run_cli("study", tmp_path / "s.yaml", "--workers", "1", "--no-dashboard", "--out", tmp_path / "out",
                timeout=600)
    assert r.returncode == 1, r.stderr
    assert "KilledWorker" in r.stdout and "Traceback" not in r.stderr


def test_workers_started_in_another_folder_run_a_study_of_a_local_graph(tmp_path):
    """`dask scheduler` and a `dask worker` started in an empty folder of their own; the study's
    graph is a file beside the study (including another), which the worker never sees on disk,
    and the study named by a path relative to the client's folder (the README's way). The study
    folder then copied elsewhere and run on the same store: no file changed, every row stands. The
    worker keeps one copy of the graph's files in its cache folder, none in its temporary one."""
    import shutil
    import socket
    import subprocess
    import sys
    import time

    mine, elsewhere = tmp_path / "mine", tmp_path / "elsewhere"
    mine.mkdir(), elsewhere.mkdir()
    shutil.copy(ROOT / "graphs" / "ball_on_plate_pose.yaml", mine / "ctl.yaml")
    (mine / "loop.yaml").write_text(SIM.read_text().replace("include: ball_on_plate_pose.yaml", "include: ctl.yaml"))
    (mine / "s.yaml").write_text("graph: loop.yaml\nscenarios: {step: {reference.kind: step, duration: 0.5}}\n"
                                 "vary: {ctl.kp: {values: [1.2, 1.5]}}\nmetrics: [max_tilt_rad]\n")
    with socket.socket() as so:
        so.bind(("127.0.0.1", 0))
        port = so.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    (tmp_path / "tmp").mkdir()
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False", "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "TMPDIR": str(tmp_path / "tmp")}
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                              str(port), "--no-dashboard"], cwd=elsewhere, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, env=env)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1",
                               "--nthreads", "1", "--no-dashboard"], cwd=elsewhere, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, env=env)
    try:
        r = None
        for _ in range(30):  # the scheduler up, and a worker with it
            r = run_cli("study", "mine/s.yaml", "--scheduler", address, "--out", "out", cwd=tmp_path)
            if r.returncode == 0 or "cannot connect" not in r.stderr:
                break
            time.sleep(1)
        assert r.returncode == 0, r.stdout + r.stderr
        rows = rows_of(tmp_path / "out")
        assert len(rows) == 2 and {x["status"] for x in rows} == {"ok"}
        shutil.copytree(mine, tmp_path / "copied")
        r = run_cli("study", "copied/s.yaml", "--scheduler", address, "--out", "out", cwd=tmp_path)
        assert r.returncode == 0 and "2 already in out" in r.stdout, r.stdout + r.stderr
        assert len(rows_of(tmp_path / "out")) == 2
        copies = list((tmp_path / "cache" / "plateflow" / "study-files").iterdir())
        assert len(copies) == 1, copies  # the first run's files, once for the worker's batches and margins
        held = {str(f.relative_to(copies[0])) for f in copies[0].rglob("*") if f.is_file()}
        assert held == {str((mine / n).resolve())[1:] for n in ("ctl.yaml", "loop.yaml")}, held
        assert not [f for f in (tmp_path / "tmp").iterdir() if f.name.startswith("plateflow")]
    finally:
        for p in (worker, sched):
            p.terminate()
            p.wait(timeout=30)


def test_a_scheduler_on_a_closed_port_fails_within_5_s(tmp_path):
    """`--scheduler` at a port nobody listens on: one line and exit 2 after the study's own 5 s
    connect timeout, not distributed's 30 s."""
    import socket
    import time

    with socket.socket() as so:
        so.bind(("127.0.0.1", 0))
        port = so.getsockname()[1]
    import subprocess
    import sys

    f = study_file(tmp_path, "scenarios: {step: {reference.kind: step, duration: 0.5}}\n")
    t0 = time.monotonic()  # the process's own start on this machine now: its imports and the study's check
    subprocess.run([sys.executable, "-c", "import distributed; from plateflow.runners.study.spec import load_study; "
                    f"load_study({str(f)!r})"], check=True, timeout=300)
    start = time.monotonic() - t0
    t0 = time.monotonic()
    r = run_cli("study", f, "--scheduler", f"tcp://127.0.0.1:{port}")
    assert r.returncode == 2 and f"--scheduler tcp://127.0.0.1:{port}: cannot connect" in r.stderr
    # the 5 s timeout beside twice the start-up as loaded as it is, so a loaded host (start-up
    # 4.2 s, the run 12.4 s) passes: well under distributed's own connect timeout of 30 s
    assert time.monotonic() - t0 < min(5 + 2 * start + 2, 25)


def test_wilson_interval_by_hand():
    """k = 3 of n = 20 at z = 1.96: centre (0.15 + 0.09604) / 1.19208, half-width
    1.96 sqrt(0.15 * 0.85 / 20 + 0.96040 / 1600) / 1.19208: (0.0524, 0.3604)."""
    from plateflow.runners.study.report import wilson

    lo, hi = wilson(3, 20)
    assert lo == pytest.approx(0.05236, abs=1e-4) and hi == pytest.approx(0.36040, abs=1e-4)
    assert wilson(0, 10)[0] == 0.0 and wilson(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)


def test_a_monte_carlo_study_prints_pooled_percentiles_and_a_failure_rate(tmp_path, client):
    from plateflow.runners.study import report

    study = load_study(study_file(tmp_path, """
scenarios: {step: {reference.kind: step, duration: 1}}
vary: {camera.noise: {uniform: [0.0005, 0.002]}}
sampling: random
samples: 6
metrics: [max_tilt_rad]
"""))
    run_study(study, tmp_path / "out", client, progress=False)
    text = report.summary(study, tmp_path / "out")
    tilts = np.degrees([r["max_tilt_rad"] for r in rows_of(tmp_path / "out")])
    p5, p50, p95 = np.percentile(tilts, [5, 50, 95], method="inverted_cdf")  # each a run's own value
    assert f"max_tilt (deg): p5 {p5:.3g}, p50 {p50:.3g}, p95 {p95:.3g}" in text
    assert "failure rate 0/6 = 0.0 % (Wilson 95 %: 0.0 - 39.0 %)" in text


def test_pooled_percentiles_count_the_runs_that_never_settled():
    """40 runs, 21 of which never settled (inf) and 19 settled at 1.01 ... 1.19 s, one NaN (a
    scenario without the metric): the percentiles are runs' own values (inverted CDF) over the
    40 runs that have the metric: p5 is the 2nd smallest (ceil(0.05 * 40) = 2), 1.02 s; p50 the
    20th, past the 19 settled: never; p95 never; and the count is printed."""
    from types import SimpleNamespace

    from plateflow.runners.study.report import _pooled

    settle = [1.0 + 0.01 * k for k in range(1, 20)] + [math.inf] * 21 + [math.nan]
    cols = {"status": np.array(["ok"] * 41, dtype=object), "settling_s": np.array(settle, dtype=object)}
    study = SimpleNamespace(cells=[{}] * 41, seeds=1)
    lines = _pooled(study, cols, np.ones(41, bool), ["settling_s"])
    assert lines[1] == "  settling_s: p5 1.02, p50 never, p95 never (21 of 40 runs never)"


def test_a_metric_of_ones_own_is_computed_on_the_worker_and_stored(tmp_path, client):
    """custom_metrics: my_metrics.py:score, a function of the run's Recording; its number is
    a column like the built-in ones, equal to the same function on the run made here. A
    built-in metric a scenario does not compute (overshoot of a circle) stays NaN, the run ok."""
    (tmp_path / "my_metrics.py").write_text(
        "import numpy as np\n\n\ndef score(run):\n"
        "    late = run.t >= 0.5\n"
        "    return {'mean_abs_x_m': float(np.mean(np.abs(run.X[late, 0]))), 'samples': float(run.t.size)}\n")
    f = study_file(tmp_path, """
scenarios:
  step: {reference.kind: step, reference.amplitude: 0.05, duration: 1}
  circle: {reference.kind: circle, duration: 1}
vary: {ctl.kp: {values: [1.2, 1.5]}}
custom_metrics: my_metrics.py:score
metrics: [overshoot_pct, mean_abs_x_m]
""")
    study = load_study(f)
    run_study(study, tmp_path / "out", client, progress=False)
    from plateflow.runners.study.report import summary
    from plateflow.runners.study.runs import Recording

    circles = [r for r in rows_of(tmp_path / "out") if r["scenario"] == "circle"]
    assert len(circles) == 2 and all(r["status"] == "ok" and math.isnan(r["overshoot_pct"]) for r in circles)
    rows = {r["ctl.kp"]: r for r in rows_of(tmp_path / "out") if r["scenario"] == "step"}
    for kp in (1.2, 1.5):
        g, rec, _ = simulate(SIM, 1.0, {"reference.kind": "step", "reference.amplitude": 0.05, "ctl.kp": kp})
        run = Recording.of(rec, "step")
        want = float(np.mean(np.abs(run.X[run.t >= 0.5, 0])))
        assert rows[kp]["mean_abs_x_m"] == want and rows[kp]["status"] == "ok"
    assert "mean_abs_x (mm) mean/p95/worst" in summary(study, tmp_path / "out")
    with pytest.raises(StudyError, match="has no function scor"):
        f.write_text(f.read_text().replace(":score", ":scor"))
        load_study(f)


def test_tune_gives_the_same_trials_on_one_and_two_workers_and_runs_each_trials_values(tmp_path):
    """The ask batch is fixed (4), so the TPE sees the same history whatever the cluster; and a
    trial's figure is that of the runs made with the trial's values (simulated here, one by one)."""
    from plateflow.runners.study.tune import load_tuning, tune

    f = study_file(tmp_path, """
scenarios: {step: {reference.kind: step, reference.amplitude: 0.05, duration: 1}}
metrics: [overshoot_pct, max_tilt_rad]
margins: {open_at: [ctl.pid_x.u, ctl.pid_y.u]}
tune:
  params: {ctl.kp: [1.0, 1.8]}
  objective: {metric: max_tilt_rad, scenario: step}
  constraints: {phase_margin_deg: ">= 30", on_plate: always}
  trials: 5
""")
    study = load_study(f)
    results = []
    for workers in (1, 2):
        c = client_for(None, workers, dashboard=False)
        try:
            ost, _ = tune(study, load_tuning(study, study.tune), c, seed=3, log=lambda line: None)
        finally:
            close(c)
        results.append([(t.params["ctl.kp"], t.user_attrs["figures"]["objective"]) for t in ost.trials])
    assert results[0] == results[1] and len(results[0]) == 5
    for kp, objective in results[0][:2]:
        _, rec, _ = simulate(SIM, 1.0, {"reference.kind": "step", "reference.amplitude": 0.05, "ctl.kp": kp})
        assert objective == rec.scores()["max_tilt_rad"]


def test_margins_added_to_a_finished_study_are_computed_without_rerunning_the_runs(tmp_path, client):
    from plateflow.runners.analysis.linearize import operating_point
    from plateflow.runners.analysis.loop import loop_at
    from plateflow.runners.study import report

    body = """
scenarios: {step: {reference.kind: step, duration: 0.5}}
vary: {ctl.kd: {values: [0.6, 0.8]}}
metrics: [max_tilt_rad]
"""
    f = study_file(tmp_path, body)
    assert run_study(load_study(f), tmp_path / "out", client, progress=False).runs == 2
    f.write_text(f.read_text() + "margins: {open_at: ctl.pid_x.u}\n")
    study = load_study(f)
    res = run_study(study, tmp_path / "out", client, progress=False)
    assert (res.runs, res.analysed, res.skipped) == (0, 2, 2)
    text = report.summary(study, tmp_path / "out")
    for kd in (0.6, 0.8):
        pm = loop_at(operating_point(SIM, "home", {"ctl.kd": kd}), "ctl.pid_x.u").pm_deg
        assert f"{pm:.3g}" in text


# --- the studies' mutation survivors ---------------------------------------------------------
def test_runs_count_cells_scenarios_and_seeds_and_a_range_may_have_max_cells_values(tmp_path):
    from plateflow.runners.study.spec import MAX_CELLS

    s = load_study(study_file(tmp_path, """
scenarios: {a: {duration: 1}, b: {duration: 1}}
vary: {x.y: {values: [1, 2, 3]}}
seeds: 4
"""), check=False)
    assert s.runs == 3 * 2 * 4
    big = load_study(study_file(tmp_path, f"vary: {{x.y: {{range: [0, 1], count: {MAX_CELLS}}}}}\n", "big.yaml"),
                     check=False)
    assert len(big.cells) == MAX_CELLS


def test_malformed_yaml_in_a_study_file_names_its_line(tmp_path):
    f = study_file(tmp_path, "scenarios: {step: {duration: 1}}\nvary: [a, b\n")
    with pytest.raises(StudyError, match=r"s\.yaml:4: not YAML"):
        load_study(f)


def test_rows_of_an_older_store_without_provenance_are_redone_and_say_so(tmp_path, client):
    import pyarrow.parquet as pq

    from plateflow.runners.study.engine import units_to_do
    from plateflow.runners.study.provenance import PARTS

    study = load_study(study_file(tmp_path, """
scenarios: {step: {reference.kind: step, duration: 0.5}}
vary: {ctl.kp: {values: [1.2, 1.5]}}
metrics: [max_tilt_rad]
"""))
    run_study(study, tmp_path / "out", client, progress=False)
    for f in (tmp_path / "out" / "runs").glob("*.parquet"):  # as an older plateflow wrote them
        t = pq.read_table(f)
        pq.write_table(t.drop_columns([c for c in PARTS if c in t.column_names]), f)
    why = {}
    units = units_to_do(study, Store(tmp_path / "out"), why)
    assert sum(len(u[5]) for u in units) == 2 and why == {"it has no provenance (an older store)": 2}


def test_study_set_file_overrides_the_files_set_and_the_cells_still_win(tmp_path):
    """--set-file (identify's or tune's overrides) goes over the study file's set:, under the
    scenario's and the varied values; a file that is not there is one line, exit 2."""
    f = study_file(tmp_path, """
set: {ctl.kp: 1.5, camera.noise: 0.002}
scenarios: {step: {reference.kind: step, duration: 0.5, camera.latency: 0.05}}
vary: {ctl.kd: {values: [0.4, 0.5]}}
metrics: [max_tilt_rad]
""")
    study = load_study(f, set_file={"ctl.kp": 1.2, "camera.latency": 0.1, "ctl.kd": 0.9})
    for cell in study.cells:
        over = study.overrides(cell, study.scenarios[0])
        assert over["ctl.kp"] == 1.2 and over["camera.noise"] == 0.002  # the file over set:, set: kept
        assert over["camera.latency"] == 0.05 and over["ctl.kd"] == cell["ctl.kd"]  # the scenario's, the cell's
    r = run_cli("study", f, "--set-file", tmp_path / "none.yaml", cwd=tmp_path)
    assert r.returncode == 2 and "--set-file" in r.stderr and "cannot read" in r.stderr and "Traceback" not in r.stderr


def test_a_scenarios_duration_edited_invalidates_that_scenarios_rows_only():
    """The provenance of every (cell, scenario) before and after the circle's duration goes from
    1.5 to 2 s: prov_run changes for the circle's cells, nothing else changes anywhere."""
    import tempfile
    from pathlib import Path

    from plateflow.runners.study.provenance import PARTS

    with tempfile.TemporaryDirectory() as d:
        before = load_study(study_file(Path(d), TINY), check=False)
        after = load_study(study_file(Path(d), TINY.replace("reference.period: 1.0, duration: 1.5",
                                                            "reference.period: 1.0, duration: 2")), check=False)
    before.files = after.files = {}
    changed = set()
    for cell in before.cells:
        for sc_b, sc_a in zip(before.scenarios, after.scenarios):
            pb, pa = before.provenance(cell, sc_b), after.provenance(cell, sc_a)
            changed |= {(sc_b.name, part) for part in PARTS if pb[part] != pa[part]}
    assert changed == {("circle", "prov_run")}


def test_a_copy_of_graph_files_unused_for_30_days_is_removed_and_a_cut_file_written_whole(tmp_path, monkeypatch):
    """A worker process's first copy prunes the cache folder: a copy last used 31 days ago is
    removed, the one in use kept, and its file cut short by a killed writer written whole again."""
    import time
    from pathlib import Path

    from plateflow.runners.study import provenance

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(provenance, "_materialized", {})
    files = {str(tmp_path / "g.yaml"): "rate: 100\n"}
    used = Path(provenance.materialize(files, str(tmp_path / "g.yaml")))
    folder = provenance.copies_folder()
    stale = folder / "0123456789abcdef"
    (stale / "x").mkdir(parents=True)
    month = time.time() - 31 * 86400
    os.utime(stale, (month, month))
    used.write_text("rate: 1")  # cut short by a killed writer
    monkeypatch.setattr(provenance, "_materialized", {})  # another process
    assert Path(provenance.materialize(files, str(tmp_path / "g.yaml"))) == used
    assert used.read_text() == "rate: 100\n"
    assert [f.name for f in folder.iterdir()] == [used.relative_to(folder).parts[0]]


def test_an_edited_custom_metrics_file_is_the_new_function_on_a_worker_that_had_the_old():
    """custom_function keyed by the file's text: a worker that imported score() returning 1 runs the
    edited score() returning 2, and the first text again gives the first function."""
    from plateflow.runners.study.runs import custom_function

    v1 = {"file": "m.py", "function": "score", "text": "def score(run):\n    return {'x': 1.0}\n"}
    v2 = {**v1, "text": "def score(run):\n    return {'x': 2.0}\n"}
    assert custom_function(v1)(None) == {"x": 1.0}
    assert custom_function(v2)(None) == {"x": 2.0}
    assert custom_function(v1)(None) == {"x": 1.0}


def test_a_cells_margins_are_each_the_worst_over_loops_whose_margins_differ():
    """ctl.pid_y.kp 2.2 against pid_x's 1.3: the y loop has the lesser phase margin and the greater
    peak sensitivity, the x loop the lesser gain margin (a stiffer loop crosses later and keeps
    more gain margin here). The cell reports each figure's worst, whichever loop it comes from and
    in either order of open_at; each loop measured on its own by the analysis."""
    from plateflow.runners.analysis.linearize import operating_point
    from plateflow.runners.analysis.loop import loop_at
    from plateflow.runners.study.runs import margins

    over = {"ctl.pid_y.kp": 2.2}
    op = operating_point(str(SIM), "home", over)
    x, y = loop_at(op, "ctl.pid_x.u"), loop_at(op, "ctl.pid_y.u")
    assert y.pm_deg < x.pm_deg - 5 and x.gm_db < y.gm_db - 0.1 and y.ms > x.ms + 0.1  # asymmetric both ways
    want = {"cell": "c", "phase_margin_deg": y.pm_deg, "gain_margin_db": x.gm_db, "peak_sensitivity": y.ms, "analysis": "ok"}
    for open_at in (["ctl.pid_x.u", "ctl.pid_y.u"], ["ctl.pid_y.u", "ctl.pid_x.u"]):
        got = margins(str(SIM), "c", over, open_at)
        assert got.keys() == want.keys() and (got["cell"], got["analysis"]) == ("c", "ok")
        for k in ("phase_margin_deg", "gain_margin_db", "peak_sensitivity"):
            assert got[k] == pytest.approx(want[k], rel=1e-9), (open_at, k)
