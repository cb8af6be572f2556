"""The robot graph's tick against the DDS binding's floor, with the emulated UR driver in a second process.

`plateflow emulate-robot` (the UR driver's topics and the ball tracker over DDS, loopback only)
runs beside this process; with --cpu, on the other CPUs (a rig keeps the loop's CPU for the loop:
the driver and the rest on the others). In this process, at each rate (30 Hz and 500 Hz), after a
sleep and with --spin, two loops tick interleaved on one timeline, each at the rate, each on its
own wall clock, the floor's deadlines half a period after the graph's:
  (a) the floor: a bare loop that does what any DDS client of these topics must do each tick,
      with no graph: take the joint states, the ball samples and the arm's three status topics
      (cyclonedds-python's own readers and deserialisation) and write one JointTrajectory (its own serialisation and writer): the
      graph's last command while the gate sends, else the joints measured (the arm follows the
      graph; the emulator takes both streams);
  (b) graphs/robot_ros2.yaml as `plateflow run --realtime` runs it (the gate, the estimator,
      the controller, the DDS blocks; the blocks' numba kernels, `--jit auto`), and with
      --python, in rows of their own, the graph with `--jit off` (every block in Python).
Interleaved tick by tick, both loops meet the same machine: this one is shared and changes speed
under a run (every block 2-3x slower for seconds at a time, the host's); loops run one after the
other, in chunks of seconds, drew different spells (their chunks' p50 ratios spread 0.6-3.6).
Each row runs --runs times, a new graph each time, the rows in turn. Printed per row: compute per
tick p50 / p99 (us) over all its ticks, their ratios (b)/(a), the range of the p50 ratio over
2 s windows (how much the machine moved under them), late and missed ticks, the longest compute
(us: a late tick that no compute near the period explains is the host's, which stalls this VM
for ms at times), how many of the late and missed ticks the loops' computes explain ("by
compute", LateTicks: the rest are the host's or the OS's stalls, and which loop they fall on is
chance), the least share of the graph's ticks on which the gate was balancing (a gate
that holds, on data gone stale because the emulator is starved of CPU, does less: such a row
flatters the graph); and, for the graph alone, a cProfile breakdown of a run by part (DDS read
and deserialise, the blocks, the gate, serialise and write). Targets: p50 ratio <= 1.5, p99
ratio <= 2, at 500 Hz no more late or missed ticks than the floor's.

Interleaving flatters both loops' caches: each tick runs half a period after the other's. So
first, before this process is tuned, each loop also runs alone, a process of its own on the
same CPU at the same priority, one after the other, each rate in turn: the floor (BareLoop,
writing the joints it measured), the graph (runners.fixedrate.run, as above) and what a user
runs, `plateflow run graphs/robot_ros2.yaml --realtime --rate R --duration S [--cpu --priority]`,
whose compute p50/p99 and late/missed ticks are read from its own report. Printed: the three
loops' p50/p99, the CLI's ratios to the floor (targets: p50 <= 1.3 at 500 Hz, <= 1.5 at 30 Hz,
p99 <= 2, its late and missed ticks no more than the floor's) and to the graph alone (the CLI's
own cost: 1.0 when its path adds nothing).
Run: python bench/robot.py [--seconds 16] [--runs 2] [--python] [--priority 50 --cpu 1]
"""

import argparse
import contextlib
import cProfile
import json
import os
import pstats
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("CYCLONEDDS_URI", f"file://{ROOT / 'tests' / 'cyclonedds-loopback.xml'}")
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import plateflow  # noqa: E402
from plateflow.blocks.ros2 import dds  # noqa: E402
from plateflow.blocks.ros2.messages import message  # noqa: E402
from plateflow.blocks.ros2.robot_status import status_topics  # noqa: E402
from plateflow.blocks.ros2.safety_gate import RUN, STOPPED, WAIT  # noqa: E402
from plateflow.runners.fixedrate.clock import WallClock  # noqa: E402
from plateflow.runners.fixedrate.realtime import hot_path, start_dds_threads, tune_process  # noqa: E402
from plateflow.runners.fixedrate.run import run  # noqa: E402

UR = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
STATUS = status_topics("/io_and_status_controller")  # the driver's robot mode, safety mode, program running
PARTS = {"DDS read": ("dds.py", "joint_states.py", "ball.py", "robot_status.py", "cdr.py", "sub.py", "idl"),
         "gate": ("safety_gate.py", "gate_arithmetic.py"), "write": ("command.py", "pub.py")}


class BareLoop:
    """The floor: per tick, take every joint state, ball sample and status message, write one
    trajectory."""

    def __init__(self, rate: float):
        self.js = dds.reader("/joint_states", "sensor_msgs/msg/JointState")
        self.ball = dds.reader("/ball/position", "geometry_msgs/msg/PointStamped")
        self.status = [dds.reader(topic, msg, dds.LATCHED_QOS) for topic, msg in STATUS]
        self.w = dds.writer("/scaled_joint_trajectory_controller/joint_trajectory", "trajectory_msgs/msg/JointTrajectory")
        self.M = {n.rsplit("/", 1)[1]: message(n) for n in (
            "trajectory_msgs/msg/JointTrajectory", "trajectory_msgs/msg/JointTrajectoryPoint", "std_msgs/msg/Header",
            "builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")}
        self.nanosec = int(1e9 / rate)
        self.q = None  # the joints last measured

    def tick(self, q) -> bool:
        """One tick; q: the joints to send (a list), None for the joints measured. False before
        any joint state (nothing written: no work)."""
        for s in self.js.take(16):
            if hasattr(s, "position"):
                index = {name: i for i, name in enumerate(s.name)}  # the driver's order is its own
                self.q = [s.position[index[name]] for name in UR]
        for s in self.ball.take(16):
            pass
        for r in self.status:  # the arm's modes, latched, published on change
            for s in r.take(16):
                pass
        if self.q is None:
            return False
        M = self.M
        point = M["JointTrajectoryPoint"](positions=self.q if q is None else q, velocities=[], accelerations=[], effort=[],
                                          time_from_start=M["Duration"](sec=0, nanosec=self.nanosec))
        header = M["Header"](stamp=M["Time"](sec=0, nanosec=0), frame_id="")
        self.w.write(M["JointTrajectory"](header=header, joint_names=UR, points=[point]))
        return True

    def close(self):
        for e in (self.js, self.ball, *self.status, self.w):
            dds.close(e)


class LateTicks:
    """A loop's late and missed ticks, and how many of them the loops' computes explain: on the
    timeline the computes alone would give, each tick starting at its deadline or when the tick
    before it (the other loop's) ends there, whichever is later, the tick before it ends past
    its deadline + 10 % of a period. The rest are the host's stalls or the OS's (the process
    idle at the deadline, or started late and pushed on): which loop they fall on is chance.
    leader: the clock this loop's clock starts from each tick (the floor's: the graph's). Its
    own deadlines that fell among the leader's skipped ones passed in the same stall, before
    its clock started again: they count as missed, unless this loop's last tick skipped
    deadlines itself (the stall came in its wait, and its clock counted them)."""

    def __init__(self, clock: WallClock, leader: WallClock | None = None):
        self.clock, self.leader = clock, leader
        self.seen, self.by_compute, self.passed, self._led, self._skipped = (0, 0), 0, 0, 0, False

    @property
    def counts(self) -> tuple[int, int]:
        """(late, missed)."""
        return self.clock.late, self.clock.missed + self.passed

    def start(self, other_end: float) -> float:
        """After the clock's wait: this tick's start on that timeline, from the other loop's last
        tick's end on it (perf_counter s)."""
        c = self.clock
        late, missed = c.late - self.seen[0], c.missed - self.seen[1]
        due = c.deadline - missed * c.period  # the deadline it was due at, before any it skipped
        if (late or missed) and other_end > due + 0.1 * c.period:
            self.by_compute += 1
        self.seen = (c.late, c.missed)
        if self.leader is not None:
            if not self._skipped:
                self.passed += self.leader.missed - self._led
            self._led, self._skipped = self.leader.missed, missed > 0
        return max(due, other_end)


def interleaved(seconds: float, rate: float, spin: bool, compiled: bool = True, profile: bool = False) -> dict:
    """The robot graph run (`plateflow run --realtime`'s loop) with the bare loop ticking half a
    period after each of its ticks, on a wall clock of its own (profile: the graph alone, under
    cProfile). Per loop: each tick's compute (s; the bare loop's ticks with no work left out),
    its late and missed ticks and how many of them the computes explain (LateTicks); the share
    of ticks the gate was balancing."""
    g = plateflow.load_graph(ROOT / "graphs" / "robot_ros2.yaml", rate=rate, compiled=compiled)
    n, T = round(seconds * rate), 1.0 / rate
    clock, bare_clock = (WallClock(T, spin=T if spin else 5e-4) for _ in range(2))
    bare = None if profile else BareLoop(rate)
    mode, q_cmd = g.reader("mode"), g.reader("q_cmd")
    bare_compute = np.full(n, np.nan)
    running = [0]
    graph_late, bare_late, bare_end = LateTicks(clock), LateTicks(bare_clock, clock), [-np.inf]  # on LateTicks' timeline

    def command():  # what the gate sends, while it sends (running, holding, approaching, leaving safe)
        return None if mode() in (WAIT, STOPPED) else q_cmd().tolist()

    def after_tick(k):  # an observer: after the graph's tick k is timed
        ended = time.perf_counter()
        running[0] += mode() == RUN
        if bare is None:
            return
        graph_end = graph_late.start(bare_end[0]) + ended - clock.woke
        # half a period after the graph's deadline, from it each tick: a deadline the graph skipped
        # (missed) moves the floor's too, so its ticks stay between the graph's
        bare_clock.start(clock.deadline - 0.5 * T)
        bare_clock.wait()
        start = bare_late.start(graph_end)
        q = command()
        t0 = time.perf_counter()
        if bare.tick(q):
            bare_compute[k] = time.perf_counter() - t0
        bare_end[0] = start + time.perf_counter() - bare_clock.woke

    g.activate()  # the graph's readers and writer, and the bare loop's, open before the first tick
    time.sleep(0.5)  # discovery
    prof = cProfile.Profile() if profile else None
    with hot_path():
        if prof:
            prof.enable()
        res = run(g, n, clock, observers=[(1, after_tick)], finish_limit=0.0)
        if prof:
            prof.disable()
    if bare is not None:
        bare.close()
    graph_compute = np.concatenate([[np.nan], res.compute])  # tick k's compute at k (the first is not timed)
    return {"graph": graph_compute, "bare": bare_compute, "late": {"graph": graph_late.counts, "bare": bare_late.counts},
            "by compute": {"graph": graph_late.by_compute, "bare": bare_late.by_compute}, "running": running[0] / n,
            "prof": prof}


def breakdown(prof: cProfile.Profile) -> dict:
    """Seconds of the profiled chunk's own time by part of the tick."""
    out = {p: 0.0 for p in (*PARTS, "blocks")}
    for (file, _, _), (_, _, tottime, _, _) in pstats.Stats(prof).stats.items():
        part = next((p for p, files in PARTS.items() if any(f in file for f in files)), None)
        if part is None and ("/blocks/" in file or "<plateflow" in file):
            part = "blocks"
        if part is not None:
            out[part] += tottime
    return out


def alone(loop: str, seconds: float, rate: float) -> dict:
    """One loop run alone (a process of its own: `--alone LOOP`), on the wall clock after a sleep as
    `plateflow run --realtime` waits (WallClock's 0.5 ms spin): `bare`, BareLoop writing the joints
    it measured (the arm holds; ticks with no work left out), or `graph`, graphs/robot_ros2.yaml
    through runners.fixedrate.run as the interleaved rows build it. Compute p50/p99 (s), late and
    missed ticks."""
    n, clock = round(seconds * rate), WallClock(1.0 / rate, spin=5e-4)
    if loop == "graph":
        g = plateflow.load_graph(ROOT / "graphs" / "robot_ros2.yaml", rate=rate, compiled=True)
        g.activate()
        time.sleep(0.5)  # discovery
        with hot_path():
            res = run(g, n, clock, finish_limit=10.0)
        c = res.compute
    else:
        bare, compute = BareLoop(rate), np.full(n, np.nan)
        time.sleep(0.5)
        with hot_path():
            clock.start()
            for k in range(n):
                if k:
                    clock.wait()
                t0 = time.perf_counter()
                if bare.tick(None):
                    compute[k] = time.perf_counter() - t0
        bare.close()
        c = compute[1:][np.isfinite(compute[1:])]
    return {"p50": float(np.percentile(c, 50)), "p99": float(np.percentile(c, 99)), "late": [clock.late, clock.missed]}


def alone_rows(seconds: float, rate: float, cpu: int | None, priority: int | None) -> dict:
    """One take each, in turn, of the floor alone, the graph alone (`alone`) and `plateflow run
    graphs/robot_ros2.yaml --realtime` (the CLI's own loop and report: its compute p50/p99 and
    late/missed ticks parsed from the report), each a process of its own on `cpu` at `priority`."""
    tuning = [*(["--cpu", str(cpu)] if cpu is not None else []), *(["--priority", str(priority)] if priority else [])]
    out = {}
    for loop in ("bare", "graph"):
        child = subprocess.run([sys.executable, __file__, "--alone", loop, "--rate", f"{rate:g}", "--seconds", str(seconds),
                                *tuning], capture_output=True, text=True, timeout=seconds + 120)
        if child.returncode:
            raise SystemExit(f"the {loop} loop alone failed (exit {child.returncode}):\n{child.stdout}\n{child.stderr}")
        out[loop] = json.loads(child.stdout.strip().splitlines()[-1])
    cli = subprocess.run([sys.executable, "-m", "plateflow", "run", str(ROOT / "graphs" / "robot_ros2.yaml"), "--realtime",
                          "--rate", f"{rate:g}", "--duration", f"{seconds:g}", *tuning],
                         capture_output=True, text=True, timeout=seconds + 120, cwd=ROOT)
    m = re.search(r"compute per tick: p50 ([\d.]+) us, p99 ([\d.]+) us", cli.stdout)
    late = re.search(r"late ticks (\d+), missed (\d+)", cli.stdout)
    if m is None or late is None or "runs every block in Python" in cli.stderr:
        raise SystemExit(f"plateflow run gave no compiled timing report (exit {cli.returncode}):\n{cli.stdout}\n{cli.stderr}")
    out["cli"] = {"p50": float(m[1]) * 1e-6, "p99": float(m[2]) * 1e-6, "late": [int(late[1]), int(late[2])]}
    return out


@contextlib.contextmanager
def emulator(cpus: set[int] | None):
    """`plateflow emulate-robot` in a second process, on `cpus` (None: any)."""
    pin = None if cpus is None else (lambda: os.sched_setaffinity(0, cpus))
    p = subprocess.Popen([sys.executable, "-m", "plateflow", "emulate-robot"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, preexec_fn=pin)
    try:
        for line in p.stdout:
            if "running robot_emulator" in line:
                break
        yield p
    finally:
        p.terminate()
        p.wait(timeout=30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=16.0, help="of each run")
    ap.add_argument("--runs", type=int, default=2, help="of each row")
    ap.add_argument("--python", action="store_true", help="rows of the graph with --jit off")
    ap.add_argument("--priority", type=int)
    ap.add_argument("--cpu", type=int)
    ap.add_argument("--alone", choices=("bare", "graph"), help=argparse.SUPPRESS)  # alone_rows' children
    ap.add_argument("--rate", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.alone:
        start_dds_threads(None, args.cpu)
        tune_process(args.cpu, args.priority)
        print(json.dumps(alone(args.alone, args.seconds, args.rate)))
        return
    graphs = ("graph", "python") if args.python else ("graph",)
    rows = {}
    others = os.sched_getaffinity(0) - {args.cpu} if args.cpu is not None else None
    takes = {}
    with emulator(others or None):  # first: a process started after tuning would inherit this one's CPU and SCHED_FIFO
        for _ in range(args.runs):  # each a process of its own, before this one is tuned
            for rate in (30.0, 500.0):
                takes.setdefault(rate, []).append(alone_rows(args.seconds, rate, args.cpu, args.priority))
        start_dds_threads(None, args.cpu)  # Cyclone's threads on the other CPUs, at normal priority
        granted, warnings = tune_process(args.cpu, args.priority)
        for w in warnings:
            print(f"warning: {w}")
        for _ in range(args.runs):
            for loop in graphs:
                for rate in (30.0, 500.0):
                    for spin in (False, True):
                        out = interleaved(args.seconds, rate, spin, compiled=loop == "graph")
                        rows.setdefault((loop, rate, spin), []).append(out)
        prof = interleaved(args.seconds / 2, 500.0, True, profile=True)["prof"]
    where = f"the emulator on CPU {', '.join(map(str, sorted(others)))}" if others else "the emulator on any CPU"
    print(f"robot graph against the bare DDS loop, interleaved tick by tick, {args.runs} x {args.seconds:g} s a row; "
          + "; ".join(granted + [where]))
    print("  graph: as `plateflow run --realtime` runs it, the blocks' compiled kernels (numba)"
          + ("; --jit off: every block in Python, the same arithmetic" if args.python else ""))
    print(f"  {'graph':<8} {'rate':>5} {'wait':<6} {'bare p50':>9} {'p99':>6} {'graph p50':>10} {'p99':>6} {'ratio p50':>10} "
          f"{'p99':>5} {'2 s windows':>12} {'late/missed bare':>17} {'graph':>6} {'by compute bare':>16} {'graph':>6} "
          f"{'max bare':>9} {'graph':>6} {'balancing':>9}")
    for (loop, rate, spin), outs in rows.items():
        (b50, b99), (g50, g99) = (np.nanpercentile(np.concatenate([o[x] for o in outs]), [50, 99]) * 1e6
                                  for x in ("bare", "graph"))
        late = {x: tuple(np.sum([o["late"][x] for o in outs], axis=0)) for x in ("bare", "graph")}
        explained = {x: sum(o["by compute"][x] for o in outs) for x in ("bare", "graph")}
        w = int(2 * rate)  # ticks in a window
        windows = [np.nanmedian(o["graph"][i:i + w]) / np.nanmedian(o["bare"][i:i + w])
                   for o in outs for i in range(w, o["graph"].size - w + 1, w)]  # the first window left out: discovery
        spread = f"{min(windows):.2f}-{max(windows):.2f}" if windows else "runs < 4 s"  # the first window left out
        peak = {x: np.nanmax([np.nanmax(o[x]) for o in outs]) * 1e6 for x in ("bare", "graph")}
        print(f"  {'jit' if loop == 'graph' else 'jit off':<8} {rate:5g} {'spin' if spin else 'sleep':<6} {b50:9.0f} {b99:6.0f} "
              f"{g50:10.0f} {g99:6.0f} {g50 / b50:10.2f} {g99 / b99:5.2f} {spread:>12} "
              f"{'%d/%d' % late['bare']:>17} {'%d/%d' % late['graph']:>6} {explained['bare']:16d} {explained['graph']:6d} "
              f"{peak['bare']:9.0f} {peak['graph']:6.0f} "
              f"{100 * min(o['running'] for o in outs):8.0f}%")
    parts = breakdown(prof)
    total = sum(parts.values()) or 1.0
    print("  the graph's tick by part (500 Hz, spin, the graph alone, cProfile's own time): "
          + ", ".join(f"{p} {100 * s / total:.0f} %" for p, s in parts.items()))
    print("each loop alone (a process of its own, the same CPU and priority, after a sleep, one after the other): the bare "
          "loop, the graph (runners.fixedrate.run as above) and `plateflow run graphs/robot_ros2.yaml --realtime` (its "
          "report); compute in us, the median of the takes' p50 and p99; ratios to the bare loop")
    print(f"  {'rate':>5} {'bare p50':>9} {'p99':>6} {'graph p50':>10} {'p99':>6} {'CLI p50':>8} {'p99':>6} "
          f"{'CLI/bare p50':>13} {'p99':>5} {'CLI/graph p50':>14} {'late/missed bare':>17} {'graph':>6} {'CLI':>6}")
    for rate, rows_ in takes.items():
        fig = {(x, q): float(np.median([t[x][q] for t in rows_])) * 1e6 for x in ("bare", "graph", "cli") for q in ("p50", "p99")}
        late = {x: tuple(np.sum([t[x]["late"] for t in rows_], axis=0)) for x in ("bare", "graph", "cli")}
        print(f"  {rate:5g} {fig['bare', 'p50']:9.0f} {fig['bare', 'p99']:6.0f} {fig['graph', 'p50']:10.0f} "
              f"{fig['graph', 'p99']:6.0f} {fig['cli', 'p50']:8.0f} {fig['cli', 'p99']:6.0f} "
              f"{fig['cli', 'p50'] / fig['bare', 'p50']:13.2f} {fig['cli', 'p99'] / fig['bare', 'p99']:5.2f} "
              f"{fig['cli', 'p50'] / fig['graph', 'p50']:14.2f} {'%d/%d' % late['bare']:>17} {'%d/%d' % late['graph']:>6} "
              f"{'%d/%d' % late['cli']:>6}")
    print("  targets: CLI/bare p50 <= 1.3 at 500 Hz, <= 1.5 at 30 Hz; p99 <= 2; the CLI's late and missed no more than the bare loop's")


if __name__ == "__main__":
    main()
