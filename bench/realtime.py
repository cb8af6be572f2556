"""The controller graph at 500 Hz on the wall clock, against the machine's floor.

graphs/ball_on_plate_pid.yaml run at 500 Hz (plateflow.runners.fixedrate.run.run on a WallClock inside
plateflow.runners.fixedrate.realtime.hot_path, as `plateflow run --realtime --rate 500` does, inputs fed every tick)
and, in the same invocation, the same with --live's Foxglove server publishing to a subscribed
client (another process), and a loop with the same pacing and no work: the floor this machine
gives any Python loop. They alternate in chunks (the machine is shared and noisy), 30 s each by
default. Printed for both: missed ticks, lateness p50 / p99 / max; and the ratio of the p99s;
and what one --live publish costs (p50 / p99).
Target: ratio <= 1.2 and no missed tick beyond those the floor also misses; with --live, p99
within 1.2x of without. --priority N and
--cpu K put both loops under SCHED_FIFO N on CPU K (as `plateflow run --priority --cpu` does).
Run: python bench/realtime.py [--seconds 30] [--chunk 5] [--priority 50 --cpu 1]
"""

import argparse
import contextlib
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

import plateflow  # noqa: E402
from plateflow.runners.cli import LIVE_HZ  # noqa: E402
from plateflow.runners.fixedrate.clock import WallClock  # noqa: E402
from plateflow.runners.fixedrate.realtime import hot_path, tune_process  # noqa: E402
from plateflow.runners.fixedrate.run import run  # noqa: E402
from plateflow.runners.recordings.csvfile import Replay  # noqa: E402
from plateflow.runners.recordings.live_view import LiveView  # noqa: E402

RATE = 500.0
PUBLISH_S = []  # s: each --live publish (the signals as CDR, /tf, /plate/tilt, /scene)


LIVE_CLIENT = """
import json, sys, threading
from websockets.sync.client import connect
with connect(sys.argv[1], subprotocols=["foxglove.sdk.v1"]) as ws:
    while True:
        m = ws.recv()
        if isinstance(m, str) and json.loads(m)["op"] == "advertise":
            ids = [c["id"] for c in json.loads(m)["channels"]]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i, "channelId": c} for i, c in enumerate(ids)]}))
            break
    threading.Thread(target=lambda: [None for _ in iter(ws.recv, None)], daemon=True).start()
    print("subscribed", flush=True)
    sys.stdin.read()  # until the bench closes it: then the connection closes cleanly
"""


@contextlib.contextmanager
def untuned():
    """This thread at normal priority on every CPU for the block (threads it starts keep that), then as before."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    cpus = os.sched_getaffinity(0)
    if policy != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    os.sched_setaffinity(0, range(os.cpu_count()))
    try:
        yield
    finally:
        os.sched_setaffinity(0, cpus)
        if policy != os.SCHED_OTHER:
            os.sched_setscheduler(0, policy, param)


def graph_chunk(seconds: float, live: bool = False):
    """The controller at RATE on the wall clock; with `live`, serving a subscribed Foxglove client as --live does."""
    g = plateflow.load_graph(ROOT / "graphs" / "ball_on_plate_pid.yaml", rate=RATE)
    n = round(seconds * RATE)
    t = np.arange(n) / RATE
    X = np.zeros((n, 4))
    X[:, 0] = 0.05 * np.sin(2 * np.pi * 0.5 * t)  # a moving ball: the controller does real work
    X[:, 2] = 0.05 * np.pi * np.cos(2 * np.pi * 0.5 * t)
    replay = Replay(t, {"X": X}, [], 0)
    clock = WallClock(1.0 / RATE)
    observers, view, client = [], None, None
    if live:
        with untuned():  # as in `plateflow run --live`, the server's threads start before the process is tuned
            view = LiveView(g, [("q_target", "q_target")] + [(n, n) for n in g.input_specs], port=0)
            client = subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", LIVE_CLIENT, f"ws://127.0.0.1:{view.port}"],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        client.stdout.readline()  # "subscribed"
        every, publish = view.observer(max(1, round(RATE / LIVE_HZ)))

        def timed(k):
            t0 = time.perf_counter()
            publish(k)
            PUBLISH_S.append(time.perf_counter() - t0)
        observers = [(every, timed)]
    try:
        with hot_path():
            res = run(g, n, clock, replay, observers)
    finally:
        if view is not None:
            client.stdin.close()
            client.wait()
            view.close()
    return clock, res


def floor_chunk(seconds: float):
    n = round(seconds * RATE)
    clock = WallClock(1.0 / RATE)
    with hot_path():
        clock.start()
        for _ in range(n - 1):
            clock.wait()
    return clock


def summary(lat: list, missed: int) -> tuple:
    a = np.concatenate(lat) * 1e6
    return missed, np.percentile(a, 50), np.percentile(a, 99), a.max()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="seconds of each, in all")
    ap.add_argument("--chunk", type=float, default=5.0)
    ap.add_argument("--priority", type=int)
    ap.add_argument("--cpu", type=int)
    args = ap.parse_args()
    granted, warnings = tune_process(args.cpu, args.priority)
    for warning in warnings:
        print(f"warning: {warning}")
    lat = {"graph": [], "live": [], "floor": []}
    missed = {"graph": 0, "live": 0, "floor": 0}
    compute = []
    for _ in range(max(1, round(args.seconds / args.chunk))):
        clock, res = graph_chunk(args.chunk)
        lat["graph"].append(clock.lateness().copy())
        missed["graph"] += clock.missed
        compute.append(res.timing.get("compute_p50_us", float("nan")))
        clock, _ = graph_chunk(args.chunk, live=True)
        lat["live"].append(clock.lateness().copy())
        missed["live"] += clock.missed
        clock = floor_chunk(args.chunk)
        lat["floor"].append(clock.lateness().copy())
        missed["floor"] += clock.missed
    print(f"{RATE:g} Hz on the wall clock, {args.seconds:g} s each, alternating {args.chunk:g} s chunks; "
          + "; ".join(granted))
    rows = {k: summary(lat[k], missed[k]) for k in lat}
    for k, (m, p50, p99, mx) in rows.items():
        name = {"graph": "controller graph", "live": "graph + --live", "floor": "floor (no work)"}[k]
        print(f"  {name:<17} missed {m:4d}   lateness p50 {p50:7.1f} us   p99 {p99:7.1f} us   max {mx:8.1f} us")
    print(f"  compute per tick of the graph: p50 {np.nanmedian(compute):.1f} us")
    ratio = rows["graph"][2] / rows["floor"][2] if rows["floor"][2] > 0 else float("inf")
    print(f"  p99 lateness ratio graph / floor: {ratio:.2f} (target <= 1.2); missed beyond the floor's: "
          f"{max(0, rows['graph'][0] - rows['floor'][0])}")
    ratio = rows["live"][2] / rows["graph"][2] if rows["graph"][2] > 0 else float("inf")
    print(f"  p99 lateness ratio with --live (a Foxglove client subscribed to every channel) / without: {ratio:.2f} "
          f"(target <= 1.2); missed beyond the graph's: {max(0, rows['live'][0] - rows['graph'][0])}")
    cost = np.array(PUBLISH_S) * 1e6
    print(f"  one --live publish at {LIVE_HZ:g} Hz (in the tick's slack): p50 {np.percentile(cost, 50):.0f} us, "
          f"p99 {np.percentile(cost, 99):.0f} us ({cost.size} publishes)")


if __name__ == "__main__":
    main()
