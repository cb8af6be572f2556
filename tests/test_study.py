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
    study = load_study(study_file(tmp_path, """
scenarios: {step: {reference.kind: step, duration: 3}}
vary:
  ball.x0: {values: [[0, 0, 0, 0], [0.12, 0, 0.5, 0]]}   # 3 cm from the edge at 0.5 m/s outward: it leaves
  camera.noise: {values: [0.001, -1.0]}                  # -1: the graph refuses it
seeds: 1
"""))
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
"""))
    assert len(grid.cells) == 12 and sorted({c["a.x"] for c in grid.cells}) == [0.0, 0.5, 1.0]
    lhs = load_study(study_file(tmp_path, """
vary:
  k.p: {uniform: [1.0, 2.0]}
  k.d: {loguniform: [0.01, 1.0]}
  k.n: {normal: [5.0, 0.5]}
sampling: lhs
samples: 50
seed: 7
""", "lhs.yaml"))
    p = np.array([c["k.p"] for c in lhs.cells])
    assert len(lhs.cells) == 50 and sorted(np.floor((p - 1.0) * 50).astype(int)) == list(range(50))  # one per stratum
    d = np.array([c["k.d"] for c in lhs.cells])
    assert sorted(np.floor((np.log10(d) + 2) / 2 * 50).astype(int)) == list(range(50))
    n = np.array([c["k.n"] for c in lhs.cells])
    assert abs(n.mean() - 5.0) < 0.1 and 0.4 < n.std() < 0.6
    assert load_study(tmp_path / "lhs.yaml").cells == lhs.cells  # the same file, the same cells

@pytest.mark.parametrize("body, message", [
    ("vary: {a.b: {values: []}}", "vary.a.b.values: expected a non-empty list"),
    ("vary: {a.b: {uniform: [2, 1]}}", "vary.a.b.uniform: expected [low, high] with low < high"),
    ("vary: {a.b: {uniform: [1, 2]}}", "vary.a.b: a continuous distribution needs sampling: random or lhs"),
    ("vary: {a.b: {range: [0, 1]}}", "vary.a.b.count: a range needs a count"),
    ("vary: {a.b: {gauss: [0, 1]}}", "vary.a.b: expected one of values, range"),
    ("seeds: 0", "seeds: expected a whole number 1 to 10000"),
    ("metrics: [speed]", "metrics: expected a list of"),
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
scenarios: {circle: {reference.kind: circle, reference.amplitude: 0.05, reference.period: 2.0, duration: 4}}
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


def test_a_study_logs_each_run_as_the_run_command_would(tmp_path, client):
    from plateflow.runners.cli import main
    from plateflow.runners.logs import read_log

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
    assert p.returncode == 130 and "interrupted: rerun the same command" in text and "Traceback" not in text, text
    assert 0 < kept < study.runs
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and f"{kept} already in" in again.stdout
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
