"""`plateflow emulate-robot`: the UR driver and the ball tracker over DDS, driven by the
simulator's blocks, with the faults the runner's safety checks are tested against."""

from __future__ import annotations

import argparse

from .run import cmd_run

FAULT_AFTER = 2.0  # s into the emulation: the runner is balancing by then
CATCH_UP_S = 0.1  # a tick this far behind its deadline still runs (back to back): the arm's time is the wall's

FAULTS = {
    "none": [],
    "joint-jump": [("states.fault", "jump"), ("states.fault_after", FAULT_AFTER)],
    "joint-offset": [("states.fault", "offset"), ("states.fault_after", FAULT_AFTER)],
    "duplicate-names": [("states.fault", "duplicate"), ("states.fault_after", FAULT_AFTER)],
    "joint-bias": [("states.fault", "bias"), ("states.fault_after", FAULT_AFTER), ("states.fault_value", 0.1)],
    "joint-drift": [("states.fault", "drift"), ("states.fault_after", FAULT_AFTER), ("states.fault_value", 0.05)],
    "freeze": [("states.fault", "freeze"), ("states.fault_after", FAULT_AFTER)],
    "protective-stop": [("status.fault", "protective_stop"), ("status.fault_after", FAULT_AFTER),
                        ("status.fault_for", 2.0)],
    "no-status": [("status.fault", "silent")],
    "future-stamp": [("states.fault", "future_stamp"), ("states.fault_after", FAULT_AFTER)],
    "ball-outlier": [("tracker.fault", "outlier"), ("tracker.fault_after", FAULT_AFTER)],
    "silence": [("states.fault", "silent")],
    "wrong-ball-frame": [("tracker.frame", "base")],
    "upside-down": [(f"{block}.q0", "[0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, "
                                    "-1.5707963267948966, 0]") for block in ("firmware", "command")],
}

FAULT_DOCS = {
    "none": "a healthy driver and tracker",
    "joint-jump": f"from {FAULT_AFTER:g} s, wrist_1 1 rad off for 20 ms every 0.53 s",
    "joint-offset": f"from {FAULT_AFTER:g} s, wrist_1 reported 1 rad off for good",
    "duplicate-names": f"from {FAULT_AFTER:g} s, wrist_1 named twice in every joint state",
    "joint-bias": f"from {FAULT_AFTER:g} s, wrist_1 reported 0.1 rad off (states.fault_value, states.fault_joint)",
    "joint-drift": f"from {FAULT_AFTER:g} s, wrist_1's reading drifts at 0.05 rad/s (states.fault_value)",
    "freeze": f"from {FAULT_AFTER:g} s, the joint states report a frozen arm",
    "protective-stop": f"from {FAULT_AFTER:g} s for 2 s, the safety mode is PROTECTIVE_STOP, the program stopped",
    "no-status": "no robot mode, safety mode or program state topics (an older driver)",
    "future-stamp": f"at {FAULT_AFTER:g} s, 50 ms of joint states stamped 1000 s ahead, wrist_1 0.2 rad off",
    "ball-outlier": f"at {FAULT_AFTER:g} s, one ball sample at x = 5 m",
    "silence": "no joint states at all",
    "wrong-ball-frame": "the tracker stamps its points frame_id 'base'",
    "upside-down": "the arm starts with wrist_2 at -pi/2: the plate faces down",
}

def cmd_emulate(args) -> int:
    """`plateflow run EMULATOR --realtime`, for as long as it is let run, catching up late ticks
    (up to CATCH_UP_S): the arm and the ball it plays go on moving while its process waits for a
    core, as a real one does; a controller's run skips them instead. Its DDS threads are made
    after --priority is taken, so they have it too: the driver they play takes its commands at
    its controller's priority, where threads at normal priority on a loaded PC took them up to
    0.1 s late and the arm fell behind the commands it was sent."""
    sets = [f"{k}={v}" for k, v in FAULTS[args.fault]] + list(args.set or [])  # the user's --set win
    ns = argparse.Namespace(graph=args.graph, set=sets, duration=args.duration, realtime=True, inputs=None, spin=False,
                            replay="causal",
                            log=args.log, signals=None, log_rate=args.log_rate, map=None, live=False, seed=None, plot=None, rate=None,
                            cpu=args.cpu, priority=args.priority, catch_up=CATCH_UP_S,
                            dds_at_priority=True)
    return cmd_run(ns)


def add(command, graph_cmd) -> None:
    """This module's subcommands and their options on the `plateflow` parser."""
    emulator = "graphs/robot_emulator.yaml"

    p = command("emulate-robot", ["plateflow emulate-robot", "plateflow emulate-robot --set ball.x0=[0.05,0,0,0] --log emu.csv"])
    p.add_argument("graph", nargs="?", default=emulator, help=f"emulator graph (default {emulator})")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a parameter; repeatable")
    p.add_argument("--duration", type=float, default=None, help="seconds (default: until SIGINT or SIGTERM)")
    p.add_argument("--log", metavar="OUT.csv|OUT.mcap", action="append",
                   help="log the emulator's outputs (true ball state, joints, the targets received, the "
                        "camera's measurements), as CSV or MCAP; repeatable")
    p.add_argument("--log-rate", type=float, metavar="HZ", help="log at this rate, a divisor of the base rate")
    p.add_argument("--cpu", type=int, help="pin the emulator to this CPU (Linux): keep it off the runner's")
    p.add_argument("--priority", type=int,
                   help="SCHED_FIFO priority 1-99, where the OS allows (Linux): the emulator plays the arm's controller, "
                        "which a loaded lab PC does not slow; at normal priority a starved emulator's clock falls behind")
    p.add_argument("--fault", choices=list(FAULTS), default="none",
                   help="play a fault for the runner's safety checks: " + "; ".join(f"{k}: {d}" for k, d in FAULT_DOCS.items()))
    p.set_defaults(fn=cmd_emulate)
