"""Multi-rate schedules, the clocks, CSV replay through the CLI, drawings."""

import csv
import itertools
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import CONTROLLER, POSE_CONTROLLER, ROOT
from handfused import HandFused

import plateflow
from plateflow.runners.cli import main
from plateflow.runners.fixedrate.clock import SimClock, WallClock
from plateflow.runners.fixedrate.run import run

MULTIRATE = """\
rate: 100
inputs: {u: {unit: m}}
outputs: {fast: {unit: m}, slow: {unit: m}, slower: {unit: m}}
blocks:
  g1: {type: gain, k: 1.0}
  g2: {type: gain, k: 1.0, every: 2}
  g3: {type: gain, k: 1.0, rate: 25}
connections:
  - u -> g1.u
  - g1.y -> g2.u
  - g1.y -> g3.u
  - g1.y -> fast
  - g2.y -> slow
  - g3.y -> slower
"""


def test_multirate_blocks_hold_between_their_ticks(write_graph):
    g = plateflow.load_graph(write_graph(MULTIRATE))
    assert g.sched.period == 4 and g.blocks["g3"].dt == 0.04
    rows = [g.step({"u": float(k)}) for k in range(8)]
    assert [r["fast"] for r in rows] == [0, 1, 2, 3, 4, 5, 6, 7]
    assert [r["slow"] for r in rows] == [0, 0, 2, 2, 4, 4, 6, 6]
    assert [r["slower"] for r in rows] == [0, 0, 0, 0, 4, 4, 4, 4]


def test_included_subsystem_runs_at_its_own_rate(write_graph):
    write_graph("rate: 25\ninputs: {a: {unit: m}}\noutputs: {b: {unit: m}}\n"
                "blocks: {k: {type: gain, k: 2.0}}\nconnections: [a -> k.u, k.y -> b]\n", "sub.yaml")
    g = plateflow.load_graph(write_graph(
        "rate: 100\ninputs: {u: {unit: m}}\noutputs: {y: {unit: m}}\n"
        "blocks: {sub: {include: sub.yaml, set: {k.k: 3.0}}}\nconnections: [u -> sub.a, sub.b -> y]\n"))
    assert g.sched.every["sub.k"] == 4 and g.params["sub.k.k"] == 3.0
    assert [g.step({"u": float(k)})["y"] for k in range(6)] == [0, 0, 0, 0, 12, 12]


class FakeTime:
    """perf_counter and sleep of a clock that moves only when told: sleep() lands exactly, a tick's
    work takes `work` s, and stall(s) adds a stall, so every lateness is known in advance."""

    def __init__(self, work=0.0):
        self.now, self.work = 100.0, work

    def perf_counter(self):
        self.now += 1e-7  # each reading costs a little, so a spin loop ends
        return self.now

    def sleep(self, s):
        self.now += s


def test_wall_clock_counts_missed_deadlines_and_lateness_exactly(monkeypatch):
    """Period 5 ms. Tick 10 stalls 12.5 ms: its deadline (55 ms) is 7.5 ms behind, more than a
    period, so one deadline is skipped (missed 1) and the tick runs at the next one (60 ms),
    2.5 ms late (late: over 10 % of a period). Every other tick starts on time."""
    from plateflow.runners.fixedrate import clock as clock_module

    fake = FakeTime()
    monkeypatch.setattr(clock_module, "time", fake)
    clock = WallClock(0.005, spin=5e-4)
    clock.start()
    for k in range(20):
        if k == 10:
            fake.now += 0.0125
        clock.wait()
    r = clock.report()
    assert r["ticks"] == 20 and r["missed"] == 1 and r["late"] == 1
    assert r["lateness_max_us"] == pytest.approx(2500, abs=1)
    assert r["lateness_p50_us"] == pytest.approx(0, abs=1)


def test_two_wall_clocks_interleave_from_a_given_start(monkeypatch):
    """A clock started from a given time: at t0 - T/2 of another's t0, its deadlines are at
    t0 + T/2, t0 + 3T/2, ... Waited for in turn, the two
    return alternately, T/2 apart, none late (period 4 ms on a fake clock)."""
    from plateflow.runners.fixedrate import clock as clock_module

    fake = FakeTime()
    monkeypatch.setattr(clock_module, "time", fake)
    graph, floor = WallClock(0.004, spin=5e-4), WallClock(0.004, spin=5e-4)
    graph.start()
    t0 = graph.t0
    floor.start(t0 - 0.002)
    starts = []
    for _ in range(5):
        floor.wait()
        starts.append(fake.now - t0)
        graph.wait()
        starts.append(fake.now - t0)
    np.testing.assert_allclose(starts, 0.002 * np.arange(1, 11), atol=1e-5)
    assert graph.late == floor.late == 0 and graph.missed == floor.missed == 0


def test_a_clock_started_from_anothers_deadline_each_tick_stays_half_a_period_after_it(monkeypatch):
    """As bench/robot.py drives its floor: each tick, the second clock starts T/2 before the
    first's deadline and waits once. After the floor's tick 3 (at 3.5 T) the process stalls 2.5
    periods: the graph's tick 4, due at 4 T, skips two deadlines (missed 2) and starts at 6 T,
    on a deadline; the floor's next is due half a period after it, at 6.5 T, and from then on
    the two alternate T/2 apart, none late. Started once, the floor would keep its own count of
    deadlines, two behind the graph's: its next due at 4.5 T, it would skip one and be T/2 late
    on every tick after the stall (period 4 ms on a fake clock)."""
    from plateflow.runners.fixedrate import clock as clock_module

    fake = FakeTime()
    monkeypatch.setattr(clock_module, "time", fake)
    T = 0.004
    graph, floor = WallClock(T, spin=5e-4), WallClock(T, spin=5e-4)
    graph.start()
    t0 = graph.t0
    starts = []
    for k in range(10):
        if k:
            graph.wait()
        floor.start(graph.deadline - 0.5 * T)
        floor.wait()
        starts.append(fake.now - t0)
        if k == 3:
            fake.now += 2.5 * T  # a stall after the floor's tick 3
    np.testing.assert_allclose(starts, np.array([0.5, 1.5, 2.5, 3.5, 6.5, 7.5, 8.5, 9.5, 10.5, 11.5]) * T, atol=1e-5)
    assert graph.missed == 2 and graph.late == 0 and floor.missed == 0 and floor.late == 0


def test_the_robot_bench_tells_late_ticks_its_loops_computes_explain_from_the_hosts(monkeypatch):
    """bench/robot.py's LateTicks on its two interleaved clocks, as it drives them (T = 4 ms,
    fake time). The floor's tick 2 computes 2.5 ms, past the graph's next deadline (12 ms) by
    0.5 ms: the graph's tick 3 is late, by compute. After the graph's tick 5 ends (20 ms) the
    process stalls 2.6 ms: the floor's tick 5 (due 22 ms) is late, the host's. The graph's
    tick 7 computes 6.1 ms: the floor's tick 7 (due 30 ms) skips a deadline (it starts 0.1 ms
    after the next one, on time for that), by compute, and the graph's tick 8 (due 32 ms) after
    it is late, by compute too. A stall of 2.8 ms before the floor's tick 9 (due 38 ms) makes it
    late (the host's), and its 1.8 ms of compute then ends past the graph's next deadline
    (40 ms): the graph's tick 10 is late, the host's (from its deadline, the floor's tick
    would have ended at 39.8 ms). Before the graph's tick 11 (due 44 ms) the process stalls
    9.2 ms: the graph skips a deadline and is late (48 ms: 3.2 ms), the host's, and the floor's
    deadline between (46 ms) passed in the same stall: missed, though its clock starts again
    from the graph's; its tick 11 (due 50 ms) is late, the host's. Before the floor's tick 13
    (due 58 ms) the process stalls 9.2 ms: the floor skips that deadline and is late (62 ms),
    and the graph's tick 14 (due 60 ms) skips one and is late (64 ms), the host's; the floor's
    deadline among the graph's skipped one is 62 ms, which its own clock counted: not again. A
    WallClock's `woke` is when its last wait returned."""
    sys.path.insert(0, str(ROOT / "bench"))
    from robot import LateTicks

    from plateflow.runners.fixedrate import clock as clock_module

    fake = FakeTime()
    monkeypatch.setattr(clock_module, "time", fake)
    T = 0.004
    graph, floor = WallClock(T, spin=5e-4), WallClock(T, spin=5e-4)
    g, f = LateTicks(graph), LateTicks(floor, graph)
    graph.start()
    floor_end = -np.inf
    for k in range(15):
        if k:
            fake.now += 0.0092 if k == 11 else 0.0  # a stall in the graph's wait
            graph.wait()
            assert graph.woke == fake.now
        fake.now += 0.0061 if k == 7 else 0.0  # the graph's compute
        graph_end = g.start(floor_end) + fake.now - graph.woke
        fake.now += {5: 0.0026, 9: 0.0028, 13: 0.0092}.get(k, 0.0)  # the process stalled, between its two loops' ticks
        floor.start(graph.deadline - 0.5 * T)
        floor.wait()
        start = f.start(graph_end)
        fake.now += {2: 0.0025, 9: 0.0018}.get(k, 0.0)  # the floor's compute
        floor_end = start + fake.now - floor.woke
    assert (g.counts, g.by_compute) == ((5, 2), 2)
    assert (f.counts, f.by_compute, floor.missed) == ((4, 3), 1, 2)


def test_a_wall_clock_run_reports_each_ticks_compute(write_graph, monkeypatch):
    """Tick k's work takes 1 + k % 3 ms on a fake clock: the run's compute is those, the first
    tick left out, and its p50 and p99 are theirs."""
    from plateflow.runners.fixedrate import clock as clock_module
    from plateflow.runners.fixedrate import run as run_module

    fake = FakeTime()
    monkeypatch.setattr(clock_module, "time", fake)
    monkeypatch.setattr(run_module, "time", fake)
    g = plateflow.load_graph(write_graph(MULTIRATE))
    work, tick, ticks = [1e-3 * (1 + k % 3) for k in range(30)], g.phases, itertools.count()

    def timed():
        k = next(ticks)
        fake.sleep(work[k % 30])
        tick[k % len(tick)]()

    g.phases = [timed] * len(tick)
    res = run(g, 30, WallClock(0.01, spin=5e-4))
    np.testing.assert_allclose(res.compute, work[1:], atol=1e-6)  # each clock reading moves it 0.1 us
    assert res.timing["compute_p50_us"] == pytest.approx(2000, abs=1)
    assert res.timing["compute_p99_us"] == pytest.approx(3000, abs=1)
    assert run(g, 30, SimClock(g.dt)).compute is None


def _gil_waits(spin) -> list[float]:
    """How long a thread woken every 1 ms waits for the GIL while this one runs spin() for 0.3 s,
    with the interpreter's switch interval at 100 ms (a thread that never lets go of the GIL
    then keeps it that long)."""
    import threading

    waits, stop = [], threading.Event()

    def wake():
        while not stop.is_set():
            t = time.perf_counter()
            stop.wait(0.001)  # the GIL is let go here and must be taken back to go on
            waits.append(time.perf_counter() - t - 0.001)

    old = sys.getswitchinterval()
    sys.setswitchinterval(0.1)
    thread = threading.Thread(target=wake)
    try:
        thread.start()
        time.sleep(0.01)
        spin()
    finally:
        stop.set()
        sys.setswitchinterval(old)
        thread.join()
    return waits


def test_a_spinning_wall_clock_lets_other_threads_take_the_gil():
    """--spin busy-waits for each deadline: a DDS listener on Cyclone's receive thread (which
    delivers no sample until the listener returns) must still get the GIL within the spin, not
    after the interpreter's switch interval. A plain spin loop, the control, holds it."""
    def plain():
        end = time.perf_counter() + 0.3
        while time.perf_counter() < end:
            pass

    def clock():
        c = WallClock(0.002, spin=0.002)
        c.start()
        for _ in range(150):
            c.wait()

    held = _gil_waits(plain)
    assert max(held) > 0.05, held  # the control: the waiting thread waited for the switch interval
    waits = _gil_waits(clock)
    assert len(waits) > 10 and np.median(waits) < 0.01, (len(waits), np.median(waits))


def test_replay_round_trip_reproduces_hand_fused(tmp_path):
    src = ROOT / "graphs" / "examples" / "step_replay.csv"
    out = tmp_path / "out.csv"
    assert main(["run", str(CONTROLLER), "--inputs", str(src), "--log", str(out)]) == 0
    with open(src) as f:
        rows = list(csv.DictReader(f))
    with open(out) as f:
        logged = list(csv.DictReader(f))
    assert len(logged) == len(rows) == 300
    g = plateflow.load_graph(CONTROLLER)
    p = g.params
    hand = HandFused(g.dt, p["kp"], p["ki"], p["kd"], p["i_max"], p["u_max"], p["clip.limit"], p["lowpass.tau"])
    worst = 0.0
    for row, log in zip(rows, logged):
        X = np.array([float(row[f"X[{i}]"]) for i in range(4)])
        r = np.array([float(row[f"r[{i}]"]) for i in range(4)])
        q = np.array([float(row[f"q[{i}]"]) for i in range(6)])
        q_target = np.array([float(log[f"q_target[{i}]"]) for i in range(6)])
        worst = max(worst, np.abs(q_target - hand.step(X, r, q)).max())
    assert worst <= 1e-12
    assert float(logged[3]["t"]) == 3 / 30


def test_replay_with_bad_cells_holds_and_reports(tmp_path, capsys):
    src = tmp_path / "in.csv"
    src.write_text("t,X[0],X[1],X[2],X[3]\n0,0.1,0,0,0\n0.0333,oops,0,0,0\n")
    out = tmp_path / "out.csv"
    assert main(["run", str(CONTROLLER), "--inputs", str(src), "--log", str(out), "--signals", "pid_x.u"]) == 0
    text = capsys.readouterr().out
    assert "X 1" in text and "1 unreadable cells" in text
    with open(out) as f:
        rows = list(csv.DictReader(f))
    # X held at (0.1, 0, 0, 0) on the second tick: u = clip(kp e_p + ki I + kd e_v) with the
    # controller file's kp 1.3, ki 0, kd 0.7 and u_max 0.15: 1.3 * 0.1 = 0.13 on both ticks
    assert len(rows) == 2 and [float(r["pid_x.u"]) for r in rows] == pytest.approx([0.13, 0.13], abs=1e-12)


def test_replay_unknown_column_exits_2(tmp_path):
    src = tmp_path / "in.csv"
    src.write_text("t,Z[0]\n0,1\n")
    r = subprocess.run([sys.executable, "-m", "plateflow", "run", str(CONTROLLER), "--inputs", str(src)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "in.csv:1: column Z[0] is not an input of ball_on_plate_pid" in r.stderr and "Traceback" not in r.stderr


def test_check_json_and_draw(capsys):
    import json
    assert main(["check", str(CONTROLLER), "--json", "--set", "kp=0.7"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["order"][0] == "error" and doc["order"][-1] == "integrator"
    assert doc["shared_params"]["kp"] == 0.7
    assert {"src": "error.e_p[0]", "dst": "pid_x.e_p"} in doc["connections"]
    assert main(["draw", str(CONTROLLER)]) == 0
    dot = capsys.readouterr().out
    assert dot.startswith('digraph "ball_on_plate_pid"') and 'n_error -> n_pid_x [label="e_p[0] -> e_p"]' in dot
    assert main(["draw", str(CONTROLLER), "--mermaid"]) == 0
    assert capsys.readouterr().out.startswith("flowchart LR")


def test_replaying_a_closed_loop_recording_reproduces_the_controller_exactly(tmp_path):
    """The controller file inside the simulation (graphs/ball_on_plate_pose.yaml) and on its own,
    fed the recorded inputs, agree."""
    rec = tmp_path / "rec.csv"
    assert main(["run", str(ROOT / "graphs" / "sim_closed_loop.yaml"), "--duration", "2", "--log", str(rec),
                 "--signals", "X=ctl.X,r=ctl.r,q=ctl.q,q_target=ctl.q_target", "--log-rate", "30"]) == 0
    rows = list(csv.DictReader(open(rec)))  # one row per controller tick
    src = tmp_path / "in.csv"
    with open(src, "w", newline="") as f:
        w = csv.writer(f)
        keep = ["t"] + [f"X[{i}]" for i in range(4)] + [f"r[{i}]" for i in range(4)] + [f"q[{i}]" for i in range(6)]
        w.writerow(keep)
        for r in rows:
            w.writerow([r[c] for c in keep])
    out = tmp_path / "out.csv"
    assert main(["run", str(POSE_CONTROLLER), "--inputs", str(src), "--log", str(out)]) == 0
    replayed = list(csv.DictReader(open(out)))
    assert len(replayed) == len(rows) == 60
    assert float(rows[1]["X[0]"]) != 0.0 and float(rows[-1]["q[3]"]) != float(rows[0]["q[3]"])  # a live loop
    for a, b in zip(replayed, rows):
        assert [a[f"q_target[{i}]"] for i in range(6)] == [b[f"q_target[{i}]"] for i in range(6)]


def test_the_shipped_replay_example_is_what_its_recipe_makes(tmp_path):
    """graphs/examples/step_replay.csv against the README's command that makes it, run again:
    a change to the simulator or the controller that moves the recording fails here until the
    example is regenerated with that command."""
    from conftest import doc_text

    readme = doc_text()
    recipe = "plateflow run graphs/sim_closed_loop.yaml --signals X=ctl.X,r=ctl.r,q=ctl.q --log-rate 30 --log "
    assert recipe + "graphs/examples/step_replay.csv" in readme
    out = tmp_path / "again.csv"
    assert main(recipe.split()[1:] + [str(out)]) == 0
    shipped = np.loadtxt(ROOT / "graphs" / "examples" / "step_replay.csv", delimiter=",", skiprows=1)
    again = np.loadtxt(out, delimiter=",", skiprows=1)
    assert shipped.shape == again.shape == (300, 15)
    np.testing.assert_allclose(again, shipped, rtol=0, atol=1e-12)


def test_sigterm_ends_a_simulated_run_like_sigint(tmp_path):
    """Both signals end a simulated run after the tick they arrive in: exit 130 (cut short: a
    script can tell), the report printed, every tick up to there in the log. The test waits for
    the log to grow, not a time."""
    import signal as sig

    for s in (sig.SIGTERM, sig.SIGINT):
        log = tmp_path / f"{s.name}.csv"
        p = subprocess.Popen([sys.executable, "-m", "plateflow", "run", str(ROOT / "graphs" / "sim_closed_loop.yaml"),
                              "--duration", "3000", "--log", str(log), "--log-rate", "100"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while not (log.exists() and log.stat().st_size > 100_000):
            assert p.poll() is None
            time.sleep(0.05)
        p.send_signal(s)
        out, err = p.communicate(timeout=60)
        assert p.returncode == 130, err
        assert "(interrupted)" in out and "Traceback" not in err
        ticks = int(re.search(r"(\d+) ticks", out).group(1))
        with open(log) as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == -(-ticks // 15)  # one row per 15 base ticks (1500 Hz logged at 100 Hz), the last included


def test_more_stop_signals_while_the_run_ends_keep_its_status_and_its_report(tmp_path):
    """A first signal ends the run; then SIGINT and SIGTERM every 10 ms until the process has
    gone, through the logs' closing, the report, the plot and the interpreter's exit: the status
    is still the run's, the report whole, no traceback (two runs, the first signal SIGINT, then SIGTERM,
    the others landing at other moments). The status is 130: the run was cut short."""
    import signal as sig

    for k, first in enumerate(("SIGINT", "SIGTERM")):
        log = tmp_path / f"{k}.mcap"
        p = subprocess.Popen([sys.executable, "-m", "plateflow", "run", str(ROOT / "graphs" / "sim_closed_loop.yaml"),
                              "--duration", "3000", "--log", str(log), "--plot", str(tmp_path / f"{k}.png")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while not (log.exists() and log.stat().st_size > 20_000):
            assert p.poll() is None
            time.sleep(0.02)
        p.send_signal(getattr(sig, first))
        n = 0
        while p.poll() is None:
            try:
                p.send_signal(sig.SIGINT if n % 2 else sig.SIGTERM)
            except ProcessLookupError:
                break
            n += 1
            time.sleep(0.01)
        out, err = p.communicate(timeout=60)
        assert p.returncode == 130, (k, n, err[-2000:])
        assert "(interrupted)" in out and "plot: " in out and "log: " in out and "Traceback" not in err, (k, out, err)


COUNTING = """\
from plateflow.blocks.core import Block, Param, Port, register

CALLS = []


@register("counted_square")
class CountedSquare(Block):
    '''y = k u^2, a pure function; every call is recorded in CALLS.'''

    pure = True
    inputs = (Port("u", (), "m"),)
    outputs = (Port("y", (), "m"),)
    params = (Param("k", "float", 1.0, "gain"),)

    def output(self, u):
        CALLS.append(self.name)
        return self.k * u * u


@register("counted_square_with_state")
class CountedSquareWithState(CountedSquare):
    '''The same arithmetic, not declared pure.'''

    pure = False
"""


def test_a_pure_block_of_the_same_parameters_and_inputs_is_computed_once(write_graph, tmp_path):
    """Two pure blocks of one type, parameters and input: one call a tick, both outputs its
    value. Another parameter, another input or a block not declared pure: called for itself."""
    (tmp_path / "counting.py").write_text(COUNTING)
    g = plateflow.load_graph(write_graph(
        "rate: 10\nimports: [./counting.py]\ninputs: {u: {unit: m}, v: {unit: m}}\n"
        "outputs: {ya: {unit: m}, yb: {unit: m}, yc: {unit: m}, yd: {unit: m}, ye: {unit: m}, yf: {unit: m}}\n"
        "blocks:\n"
        "  a: {type: counted_square, k: 2.0}\n  b: {type: counted_square, k: 2.0}\n"
        "  c: {type: counted_square, k: 3.0}\n  d: {type: counted_square, k: 2.0}\n"
        "  e: {type: counted_square_with_state, k: 2.0}\n  f: {type: counted_square_with_state, k: 2.0}\n"
        "connections: [u -> a.u, u -> b.u, u -> c.u, v -> d.u, u -> e.u, u -> f.u,\n"
        "              a.y -> ya, b.y -> yb, c.y -> yc, d.y -> yd, e.y -> ye, f.y -> yf]\n"))
    calls = sys.modules[type(g.blocks["a"]).__module__].CALLS
    for u, v in ((1.5, 0.5), (-2.0, 4.0)):
        calls.clear()
        y = g.step({"u": u, "v": v})
        assert sorted(calls) == ["a", "c", "d", "e", "f"]  # b is a's
        assert y == {"ya": 2 * u * u, "yb": 2 * u * u, "yc": 3 * u * u, "yd": 2 * v * v, "ye": 2 * u * u, "yf": 2 * u * u}


def test_the_robot_graph_computes_the_plate_kinematics_once_a_tick():
    """The estimator's kinematics and the controller's own take the same joints with the same
    mount: one pinocchio pass, whose outputs both carry (the controller's, checked against
    pinocchio by hand)."""
    import pinocchio as pin

    g = plateflow.load_graph(ROOT / "graphs" / "robot_ros2.yaml", compiled=False)
    assert "# ctl.kin (kinematics): the outputs of kin," in g.source
    q = np.array([0.1, -1.4, 1.5, -1.6, 1.4, 0.2])
    g.blocks["joints"].q = q  # no reader before activate(): the source gives the joints it holds
    g.phases[0]()
    own = g.blocks["ctl.kin"]
    J = pin.computeFrameJacobian(own.model, own.data, q, own._fid, pin.LOCAL_WORLD_ALIGNED)
    for name in ("kin", "ctl.kin"):
        np.testing.assert_array_equal(g.read(f"{name}.R_WP"), own.data.oMf[own._fid].rotation)
        np.testing.assert_array_equal(g.read(f"{name}.J_r"), J[3:])


def test_a_run_of_a_million_seconds_keeps_its_memory_bounded_and_shows_progress():
    """`--duration 1000000` (1.5e9 base ticks): the recorder of the metrics and plot keeps at most
    MAX_RECORD samples (one every 1 s of the run here, not 10^8 at 100 Hz: 20 GB), so the
    process stays under 1 GB; without a terminal a progress line comes every 10 s, and SIGINT ends it with the
    report. Memory is read from the process's own peak (VmHWM) after the first line."""
    import select
    import signal as sig

    from plateflow.runners.ballplate.scenario import MAX_RECORD, BallRun

    g = plateflow.load_graph(ROOT / "graphs" / "sim_closed_loop.yaml")
    rec = BallRun.find(g, 1_000_000 * 1500)
    assert rec.t.size <= MAX_RECORD + 2 and rec.every == 1500  # 3 base ticks a plant tick x ceil(1.5e9 / 3 / 10^6)
    p = subprocess.Popen([sys.executable, "-m", "plateflow", "run", str(ROOT / "graphs" / "sim_closed_loop.yaml"),
                          "--duration", "1000000", "--jit", "off"],  # not waiting on numba: the memory is the point
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 180
        status = f"/proc/{p.pid}/status"
        buf = ""
        while "s to go" not in buf:  # no terminal: a progress line every 10 s ("  0.0 % in 10 s, about ... s to go")
            assert p.poll() is None and time.monotonic() < end
            if select.select([p.stderr], [], [], 1.0)[0]:
                buf += os.read(p.stderr.fileno(), 4096).decode()
        with open(status) as f:
            peak_kb = int(next(line for line in f if line.startswith("VmHWM")).split()[1])
        p.send_signal(sig.SIGINT)
        out, _ = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130 and "(interrupted)" in out
    assert peak_kb < 1_000_000, peak_kb


def test_a_csv_replay_follows_its_t_and_skips_the_graphs_outputs(tmp_path, capsys):
    """A CSV log of the controller's inputs and its output q_target, written with rows off its
    30 Hz grid (every 0.01 s, for 3 s: 301 rows): replayed, it runs 3 s (91 ticks, not 301), each
    tick the latest row at or before it, with q_target's columns noted as outputs and not fed.
    The targets equal the controller's fed those rows by hand, tick by tick."""
    from conftest import Q_HOME

    from plateflow.graph import load_graph
    from plateflow.runners.recordings.readback import read_log

    rows_t = np.round(np.arange(301) * 0.01, 10)
    q = np.array(Q_HOME)[None, :] + 0.01 * np.sin(rows_t)[:, None]
    X = np.stack([0.02 * np.cos(rows_t), 0.01 * np.sin(rows_t), 0 * rows_t, 0 * rows_t], axis=1)
    src = tmp_path / "in.csv"
    with open(src, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t"] + [f"q[{i}]" for i in range(6)] + [f"X[{i}]" for i in range(4)] +
                   [f"q_target[{i}]" for i in range(6)])
        for k in range(301):
            w.writerow([repr(float(v)) for v in (rows_t[k], *q[k], *X[k])] + ["9"] * 6)
    out = tmp_path / "out.csv"
    assert main(["run", str(POSE_CONTROLLER), "--inputs", str(src), "--log", str(out)]) == 0
    err = capsys.readouterr().err
    assert "columns of q_target are outputs of ball_on_plate_pose, not inputs: not fed" in err
    assert "301 rows resampled onto 91 ticks" in err
    got = read_log(out)
    assert got.t.size == 91
    g = load_graph(POSE_CONTROLLER)
    for k in range(91):
        i = int(np.searchsorted(rows_t, k / 30 + 1e-9, side="right") - 1)
        want = g.step({"q": q[i], "X": X[i]})["q_target"]
        np.testing.assert_array_equal(got.signals["q_target"][k], want)


def test_a_replayed_input_is_set_where_it_changes_and_the_ticks_between_are_stepped_over(write_graph):
    """A 1000 Hz schedule whose one block (a low-pass) runs at 100 Hz, replayed 200 ticks of an input that
    holds for runs of ticks, with NaN and inf rows among them: the integrator's output equals the
    graph stepped by hand tick by tick with every row, the rejected count is the same (each
    non-finite row counted, as live), and the run calls the phase functions only at the block's
    ticks and the input's changes."""
    from plateflow.graph import load_graph
    from plateflow.runners.fixedrate.clock import SimClock
    from plateflow.runners.fixedrate.run import run
    from plateflow.runners.recordings.csvfile import Replay

    path = write_graph("""
name: held
rate: 1000
inputs: {u: {unit: "1"}}
outputs: {y: {unit: "1"}}
blocks:
  acc: {type: lowpass, n: 0, tau: 0.05, rate: 100}
connections: [u -> acc.u, acc.y -> y]
""")
    rng = np.random.default_rng(3)
    u = np.repeat(rng.normal(size=40), rng.integers(1, 19, size=40))[:200]
    assert u.size == 200
    u[[37, 38, 120]] = np.nan
    u[[150, 151]] = np.inf
    hand = load_graph(path)
    want = [hand.step({"u": float(v)})["y"] for v in u]
    g = load_graph(path)
    got, calls = [], [0]
    phases = list(g.phases)
    for i, f in enumerate(phases):
        def counted(f=f):
            calls[0] += 1
            f()
        g.phases[i] = counted
    read = g.reader("y")
    res = run(g, u.size, SimClock(g.dt), Replay(np.arange(u.size) * g.dt, {"u": u}, [], 0), [(10, lambda k: got.append(read()))],
              finish_limit=0.0)
    assert got == want[::10] and len(set(got)) > 5
    assert res.rejected == hand.rejected == {"u": 5}
    changed = np.flatnonzero(np.r_[True, (u[1:] != u[:-1]) | ~np.isfinite(u[1:])])  # a repeated inf: set again
    assert calls[0] == len(set(range(0, 200, 10)) | set(changed.tolist())) < 200
