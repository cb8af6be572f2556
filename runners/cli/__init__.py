"""The `plateflow` command: one module per command (its options and its work), the shared
options in `options`; this module builds the parser from them and runs one.

Exit status: 0 done, 1 the run was ended by a `stop` block (the ball left the plate), 2 bad input
(graph file, overrides, CSV), with the problems on stderr and no traceback, 3 the safety gate
refused to start (the arm is not at home) or stopped the commands (a fault).
"""

from __future__ import annotations

import argparse
import os
import sys

from plateflow import __version__
from plateflow.problems import BlockFailed, GraphError

from . import check, emulate, identify, library, loop_analysis, plot, run, studies
from .options import UsageError, _set_file, change_text, speed_text
from .run import LIVE_HZ

__all__ = ["main", "parser", "COMMANDS", "UsageError", "LIVE_HZ", "change_text", "speed_text"]


COMMANDS = (
    ("check", "validate a graph file and print its execution order"),
    ("run", "run a graph on the simulated clock or in real time (sim, replay or robot)"),
    ("analyze", "linearise a graph: margins, poles, Bode and Nyquist of the loop opened at a signal"),
    ("sweep", "measure the loop's frequency response with sines injected in the simulation"),
    ("emulate-robot", "play the UR driver and the ball tracker over DDS, driven by the simulator"),
    ("plot", "redraw a run's plots from its log (CSV or MCAP), or the signals named"),
    ("study", "many runs over parameters, seeds and scenarios on a Dask cluster, into Parquet; summary and plots"),
    ("tune", "search gains with Optuna over a robustness set on the Dask cluster, under margin and run constraints"),
    ("identify", "fit a model graph's parameters to a recording: estimates, intervals, an overrides file"),
    ("draw", "print the block diagram as Graphviz DOT or Mermaid"),
    ("blocks", "list the block types with their ports, parameters and origin"),
    ("schema", "print the JSON Schema of graph files (for an editor's YAML language server)"),
)

EXAMPLES = """examples:
  plateflow run graphs/sim_closed_loop.yaml --plot step.png       the closed loop, simulated
  plateflow check graphs/ball_on_plate_pid.yaml                   is the graph well formed?
  plateflow analyze graphs/sim_closed_loop.yaml --open-at ctl.pid_x.u
  python -m pytest -q -n 2                                        the tests (from a clone, on 2 cores)
"""

def _overview() -> str:
    width = max(len(c) for c, _ in COMMANDS)
    rows = "\n".join(f"  {c:<{width}}  {d}" for c, d in COMMANDS)
    return (f"usage: plateflow COMMAND [options]   (plateflow COMMAND --help for its options)\n\n"
            f"Block-diagram dataflow for real-time robot control.\n\ncommands:\n{rows}\n\n{EXAMPLES}")

def parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    ap = argparse.ArgumentParser(prog="plateflow", description="Block-diagram dataflow for real-time robot control.",
                                 epilog=EXAMPLES, formatter_class=fmt)
    ap.add_argument("--version", action="version", version=f"plateflow {__version__}")
    sub = ap.add_subparsers(dest="cmd", metavar="COMMAND")
    helps = dict(COMMANDS)

    def command(name, examples):
        return sub.add_parser(name, help=helps[name], description=helps[name], formatter_class=fmt,
                              epilog="examples:\n" + "\n".join(f"  {e}" for e in examples))

    def graph_cmd(name, examples):
        p = command(name, examples)
        p.add_argument("graph", help="YAML graph file (graphs/NAME.yaml also finds a shipped graph from any folder)")
        p.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="override a parameter (pid_x.kp=1.5, or a shared one: kp=1.5); repeatable")
        p.add_argument("--set-file", metavar="FILE.yaml",
                       help="overrides from a YAML mapping NAME: VALUE (as plateflow tune writes); --set wins")
        return p

    for module in (check, run, emulate, loop_analysis, plot, studies, identify, library):
        module.add(command, graph_cmd)
    return ap


def main(argv=None) -> int:
    """The `plateflow` command. Called as the process's own command (argv None), it ignores stop
    signals once the command has ended: a second Ctrl-C while the process exits does not change
    its status (a run notes them from the end of its loop: realtime.stop_on_signals(keep=True))."""
    import signal

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _main(argv)
    finally:
        if argv is None:  # the process exits next; its teardown resets Python's handlers, not an ignore
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        else:  # called in a process of the caller's: its handlers back
            for s, h in saved.items():
                signal.signal(s, h)


def _main(argv) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        print(_overview(), end="")
        return 2
    args, extra = parser().parse_known_args(argv)
    if extra:
        loose = [a for a in (getattr(args, "set", None) or []) if "=" not in a]
        hint = f" (--set takes NAME=VALUE in one word: --set {loose[0]}={extra[0]})" if loose else ""
        print(f"plateflow {args.cmd or ''}: unexpected argument{'s' if len(extra) > 1 else ''} "
              f"{' '.join(extra)}{hint}", file=sys.stderr)
        return 2
    if args.cmd is None:
        print(_overview(), end="")
        return 2
    try:
        if getattr(args, "set_file", None):
            args.set = _set_file(args.set_file) + list(args.set or [])
        if getattr(args, "graph", None):
            from plateflow.loader import shipped

            args.graph = str(shipped(args.graph))
        return args.fn(args)
    except GraphError as e:
        print(str(e), file=sys.stderr)
        return 2
    except BlockFailed as e:  # a block's own code raised during a run: one line, the logs kept
        print(f"error: {e}", file=sys.stderr)
        return 1
    except UsageError as e:
        print(f"plateflow: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C outside a run's own handling (loading, a summary): stop quietly
        print("plateflow: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
