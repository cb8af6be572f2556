"""`plateflow plot`: a run's figure again, from its log (CSV or MCAP)."""

from __future__ import annotations

import sys

from .options import UsageError, _writable


def cmd_plot(args) -> int:
    import os

    from plateflow.runners.recordings.readback import plot_log, read_log

    if not os.path.exists(args.log):
        raise UsageError(f"{args.log}: no such file (a log written by plateflow run --log OUT.csv or OUT.mcap)")
    if args.output is None:  # named after its log, beside the current folder's other outputs
        args.output = os.path.splitext(os.path.basename(os.path.normpath(args.log)))[0] + ".png"
    _writable(args.output, "--output")
    names = [n.strip() for n in args.signals.split(",")] if args.signals else None
    try:
        log = read_log(args.log)
        if "recovered" in log.meta:
            print(f"note: {log.meta['recovered']}", file=sys.stderr)
        title = f"{args.log}" + (f" ({log.meta['graph']})" if "graph" in log.meta else "")
        closed = None
        if not names:
            from plateflow.runners.ballplate.plot import plot_run, run_of_log

            closed = run_of_log(log)
        if closed is not None:  # a ball-on-plate closed loop: the figure `run --plot` draws
            rec, size = closed
            plot_run(rec, args.output, title, size)
            drawn = ["X_true", "r", "q"] + (["qdot"] if rec.qdot is not None else [])
        else:
            drawn = plot_log(log, args.output, names, title)
    except (OSError, ValueError) as e:
        raise UsageError(str(e)) from None
    print(f"plot: {args.output} ({', '.join(drawn)}; {log.t.size} samples, t {log.t[0]:g} to {log.t[-1]:g} s)")
    return 0


def add(command, graph_cmd) -> None:
    """This module's subcommands and their options on the `plateflow` parser."""
    p = command("plot", ["plateflow plot run.mcap", "plateflow plot out.csv --signals q_target,X_est -o targets.png"])
    p.add_argument("log", help="a run log written by plateflow run --log (OUT.csv or OUT.mcap)")
    p.add_argument("--signals", metavar="A,B", help="the signals to draw (default: all; a ball run's path first)")
    p.add_argument("--output", "-o", metavar="FILE.png", help="the PNG to write (default: the log's name, LOG.png, "
                                                                "in the current folder)")
    p.set_defaults(fn=cmd_plot)
