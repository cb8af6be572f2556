"""The robot graph's tick against the DDS binding's floor, with the emulated UR driver in a second process.

`plateflow emulate-robot` (the UR driver's topics and the ball tracker over DDS, loopback only)
runs beside this process; with --cpu, on the other CPUs (a rig keeps the loop's CPU for the loop:
the driver and the rest on the others). In this process, in alternating chunks at each rate (30 Hz and
500 Hz), after a sleep and with --spin, each loop's endpoints open and 0.5 s of discovery before
its chunk's first tick:
  (a) the floor: a bare loop on the same clock that does what any DDS client of these topics
      must do each tick, with no graph: take the joint states and the ball samples
      (cyclonedds-python's own reader and deserialisation) and write one JointTrajectory (its
      own serialisation and writer);
  (b) graphs/robot_ros2.yaml as `plateflow run --realtime` runs it (the gate, the estimator,
      the controller, the DDS blocks; the blocks' numba kernels, `--jit auto`), and with
      --python a third loop: the graph with `--jit off` (every block in Python).
A round runs the loops in turn, in the reverse order every other round, and the rounds are
many and short, so that the shared machine's changes of speed (every block 2-3x slower for
seconds at a time, the host's) land on each loop alike. Printed per row: compute per tick p50 /
p99 (us) over all the rounds' ticks, their ratios (b)/(a), the range of the rounds' own p50 ratios
(how much the machine moved under them), late and missed ticks, the longest compute (us: a late
tick that no compute near the period explains is the host's, which stalls this VM for ms at times),
the least share of the graph's ticks on which the gate was balancing (a gate that holds, on data
gone stale because the emulator is starved of CPU, does less: such a row flatters the graph);
and, for the graph, a cProfile breakdown of one chunk by part (DDS read and deserialise, the
blocks, the gate, serialise and write). Targets: p50 ratio <= 1.5, p99 ratio <= 2.
Run: python bench/robot.py [--chunk 2] [--rounds 16] [--python] [--priority 50 --cpu 1]
"""

import argparse
import contextlib
import cProfile
import os
import pstats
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
from plateflow.runners.clock import WallClock  # noqa: E402
from plateflow.runners.realtime import hot_path, start_dds_threads, tune_process  # noqa: E402
from plateflow.runners.run import run  # noqa: E402

UR = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
LOOPS = ("bare", "graph", "python")  # (a), (b), (b) with --jit off
PARTS = {"DDS read": ("dds.py", "joint_states.py", "ball.py", "robot_status.py", "cdr.py", "sub.py", "idl"),
         "gate": ("safety_gate.py", "gate_arithmetic.py"), "write": ("command.py", "pub.py")}


def bare_chunk(seconds: float, rate: float, spin: bool):
    """The floor: per tick, take every joint state and ball sample, write one trajectory."""
    js = dds.reader("/joint_states", "sensor_msgs/msg/JointState")
    ball = dds.reader("/ball/position", "geometry_msgs/msg/PointStamped")
    w = dds.writer("/scaled_joint_trajectory_controller/joint_trajectory", "trajectory_msgs/msg/JointTrajectory")
    M = {n: message(n) for n in ("trajectory_msgs/msg/JointTrajectory", "trajectory_msgs/msg/JointTrajectoryPoint",
                                 "std_msgs/msg/Header", "builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")}
    q = None  # the measured joints, sent back: the arm stays where it is
    n = round(seconds * rate)
    clock = WallClock(1.0 / rate, spin=1.0 / rate if spin else 5e-4)
    compute = np.zeros(n)
    time.sleep(0.5)  # discovery
    with hot_path():
        clock.start()
        for k in range(n):
            if k:
                clock.wait()
            t0 = time.perf_counter()
            for s in js.take(16):
                if hasattr(s, "position"):
                    index = {name: i for i, name in enumerate(s.name)}  # the driver's order is its own
                    q = [s.position[index[name]] for name in UR]
            for s in ball.take(16):
                pass
            if q is None:
                continue
            point = M["trajectory_msgs/msg/JointTrajectoryPoint"](
                positions=q, velocities=[], accelerations=[], effort=[],
                time_from_start=M["builtin_interfaces/msg/Duration"](sec=0, nanosec=int(1e9 / rate)))
            header = M["std_msgs/msg/Header"](stamp=M["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
            w.write(M["trajectory_msgs/msg/JointTrajectory"](header=header, joint_names=UR, points=[point]))
            compute[k] = time.perf_counter() - t0
    for e in (js, ball, w):
        dds.close(e)
    return compute[1:][compute[1:] > 0.0], clock.late, clock.missed  # the ticks that wrote


def graph_chunk(seconds: float, rate: float, spin: bool, profile: bool = False, compiled: bool = True):
    g = plateflow.load_graph(ROOT / "graphs" / "robot_ros2.yaml", rate=rate, compiled=compiled)
    n = round(seconds * rate)
    clock = WallClock(1.0 / rate, spin=1.0 / rate if spin else 5e-4)
    prof = cProfile.Profile() if profile else None
    mode, running = g.reader("mode"), [0]
    g.activate()  # its readers and writer, as the bare loop's: run() finds them open
    time.sleep(0.5)  # discovery, as the bare loop waits for it

    def count(k):  # after the tick's compute is timed
        running[0] += mode() == 1.0

    with hot_path():
        if prof:
            prof.enable()
        res = run(g, n, clock, observers=[(1, count)], finish_limit=0.0)
        if prof:
            prof.disable()
    t = res.timing
    t["running"] = running[0] / n  # the share of ticks the gate was balancing (not holding, not stopped)
    return res.compute, t, prof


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
    ap.add_argument("--chunk", type=float, default=2.0)
    ap.add_argument("--rounds", type=int, default=16)
    ap.add_argument("--python", action="store_true", help="a third loop: the graph with --jit off")
    ap.add_argument("--priority", type=int)
    ap.add_argument("--cpu", type=int)
    args = ap.parse_args()
    loops = LOOPS if args.python else LOOPS[:2]
    rows = {}
    others = os.sched_getaffinity(0) - {args.cpu} if args.cpu is not None else None
    with emulator(others or None):  # first: a process started after tuning would inherit this one's CPU and SCHED_FIFO
        start_dds_threads(None, args.cpu)  # Cyclone's threads on the other CPUs, at normal priority
        granted, warnings = tune_process(args.cpu, args.priority)
        for w in warnings:
            print(f"warning: {w}")
        for n in range(args.rounds):
            for rate in (30.0, 500.0):
                for spin in (False, True):
                    r = rows.setdefault((rate, spin), {**{loop: [] for loop in loops}, "late": {}, "run": []})
                    for loop in loops[::-1] if n % 2 else loops:
                        if loop == "bare":
                            c, late, missed = bare_chunk(args.chunk, rate, spin)
                        else:
                            c, t, _ = graph_chunk(args.chunk, rate, spin, compiled=loop == "graph")
                            late, missed = t["late"], t["missed"]
                            r["run"].append(t["running"])
                        r[loop].append(c * 1e6)
                        r["late"][loop] = tuple(np.add(r["late"].get(loop, (0, 0)), (late, missed)))
        _, _, prof = graph_chunk(args.chunk, 500.0, True, profile=True)
    where = f"the emulator on CPU {', '.join(map(str, sorted(others)))}" if others else "the emulator on any CPU"
    print(f"robot graph against the bare DDS loop, {args.rounds} x {args.chunk:g} s chunks each; "
          + "; ".join(granted + [where]))
    print("  graph: as `plateflow run --realtime` runs it, the blocks' compiled kernels (numba)"
          + ("; --jit off: every block in Python, the same arithmetic" if args.python else ""))
    python = f" {'--jit off p50':>13} {'p99':>7} {'ratio p50':>10} {'p99':>6}" if args.python else ""
    print(f"  {'rate':>6} {'wait':<6} {'bare p50':>9} {'p99':>7} {'graph p50':>10} {'p99':>7} {'ratio p50':>10} {'p99':>6} "
          f"{'p50 range':>11}{python} {'late/missed bare':>17} " + " ".join(f"{loop:>8}" for loop in loops[1:])
          + f" {'max bare':>9} " + " ".join(f"{loop:>6}" for loop in loops[1:]) + f" {'balancing':>9}")
    for (rate, spin), r in rows.items():
        (b50, b99), *graphs = (np.percentile(np.concatenate(r[loop]), [50, 99]) for loop in loops)
        spread = [np.median(x) / np.median(b) for x, b in zip(r["graph"], r["bare"])]  # each round's p50 ratio
        cells = [f"{x50:10.0f} {x99:7.0f} {x50 / b50:10.2f} {x99 / b99:6.2f}" for x50, x99 in graphs]
        cells.insert(1, f"{min(spread):5.2f}-{max(spread):<5.2f}")
        late = [f"{r['late'][loop][0]}/{r['late'][loop][1]}" for loop in loops]
        print(f"  {rate:6g} {'spin' if spin else 'sleep':<6} {b50:9.0f} {b99:7.0f} " + " ".join(cells)
              + f" {late[0]:>17} " + " ".join(f"{x:>8}" for x in late[1:])
              + f" {max(map(max, r['bare'])):9.0f} " + " ".join(f"{max(map(max, r[loop])):6.0f}" for loop in loops[1:])
              + f" {100 * min(r['run']):8.0f}%")
    parts = breakdown(prof)
    total = sum(parts.values()) or 1.0
    print("  the graph's tick by part (500 Hz, spin, cProfile's own time): "
          + ", ".join(f"{p} {100 * s / total:.0f} %" for p, s in parts.items()))


if __name__ == "__main__":
    main()
