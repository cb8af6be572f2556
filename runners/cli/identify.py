"""`plateflow identify`: a model graph's parameters fitted to a recording (runners.identify)."""

from __future__ import annotations

import sys

from .options import UsageError, _writable, write_whole


def table(fit) -> str:
    """Each estimate with its 95 % interval, what was not identified and why, the correlations
    among the fitted parameters and the residual RMS per signal."""
    w = max(len(e.parameter.name) for e in fit.estimates)
    lines = [f"  {'parameter':<{w}}  {'estimate':>12}  {'95 % interval':>26}  start"]
    for e in fit.estimates:
        p = e.parameter
        if p.step is not None:
            ci = f"whole steps of {p.step:.4g}"
        else:
            ci = f"[{e.value - e.half_width:.6g}, {e.value + e.half_width:.6g}]" if e.half_width < float("inf") else "unbounded"
        lines.append(f"  {p.name:<{w}}  {e.value:12.6g}  {ci:>26}  {p.start:g}")
        if p.step is not None:
            lines.append(f"  {'':<{w}}  cost at each step tried: " + ", ".join(f"{v:.4g} {c:.4g}" for v, c in sorted(e.profile.items())))
        if not e.identified:
            lines.append(f"  {'':<{w}}  not identified from this recording: {e.reason}; left at its start {p.start:g}")
    if fit.continuous:
        lines += ["", "  correlation of the fitted parameters:"]
        cw = max(len(n) for n in fit.continuous)
        for n, row in zip(fit.continuous, fit.correlation):
            lines.append(f"    {n:<{cw}}  " + "  ".join(f"{v:+.3f}" for v in row))
    lines += ["", "  residual RMS per signal (the model's units): " + ", ".join(f"{k} {v:.4g}" for k, v in fit.rms.items())]
    return "\n".join(lines)


def cmd_identify(args) -> int:
    from pathlib import Path

    import yaml

    from plateflow.blocks import jit
    from plateflow.runners.identify.fit import fit
    from plateflow.runners.identify.session import Session
    from plateflow.runners.identify.spec import IdentError, load_ident

    if args.out:
        _writable(args.out, "--out")
    if args.plot:
        _writable(args.plot, "--plot")
    windows = None
    if args.window:
        try:
            windows = [tuple(float(v) for v in w.split(",", 1)) for w in args.window]
            if any(len(w) != 2 for w in windows):
                raise ValueError
        except ValueError:
            raise UsageError(f"--window: expected FROM,TO in s, got {', '.join(args.window)}") from None
    said = []  # the first kernel compiled, once it is told

    def compiling(kernel: str):
        if not said:
            print("identify: compiling the model's kernels (numba, once after an install or an upgrade; later runs "
                  "load them from its cache)", file=sys.stderr, flush=True)
            said.append(kernel)

    with jit.announcing(compiling):  # the model's kernels, the session's and the fit's
        try:
            ident = load_ident(args.ident, recording=args.recording, windows=windows)
            session = Session(ident)
        except IdentError as e:
            raise UsageError(str(e)) from None
        print(f"identify: {len(ident.parameters)} parameters of {ident.model.name} from {ident.recording.name}: "
              f"{session.n} ticks, {session.samples} samples of {', '.join(c.output for c in ident.compare)}"
              + "".join(f"; {n}: {k} held frames (a dropped frame sent again) left out" for n, k in session.held.items() if k),
              file=sys.stderr)
        result = fit(session, progress=(lambda line: print(f"  {line}", file=sys.stderr)) if args.verbose else None)
    print(f"{ident.path.name}: {result.evaluations} simulations in {result.seconds:.1f} s")
    print(table(result))
    if result.failed:
        for why in result.failed:
            print(f"identify: the fit did not converge: {why}; nothing written (try other starts:, or check the "
                  "model's set: against how the recording began)", file=sys.stderr)
        return 1
    out = Path(args.out or f"{ident.path.stem}.identified.yaml")  # in the current folder: a shipped file's may not be writable
    overrides = result.overrides(session)
    write_whole(out, f"# plateflow identify {ident.path.name}: the identified parameters (not identified: at their starts)\n"
                + yaml.safe_dump(overrides, default_flow_style=None, sort_keys=False))
    print(f"overrides: {out} (plateflow run GRAPH, analyze GRAPH or study STUDY --set-file {out.name})")
    if args.plot:
        from plateflow.runners.identify.plot import plot_fit

        plot_fit(result, args.plot, f"{ident.path.name}: measured against simulated")
        print(f"plot: {args.plot}")
    return 0


def add(command, graph_cmd) -> None:
    """This module's subcommands and their options on the `plateflow` parser."""
    p = command("identify", ["plateflow identify graphs/examples/identify.yaml --plot fit.png",
                             "plateflow identify graphs/examples/identify_emulator.yaml --recording emu.mcap --window 0,24",
                             "plateflow identify rig.yaml --out rig.identified.yaml"])
    p.add_argument("ident", help="an identification file: recording, model graph, parameters, compared signals")
    p.add_argument("--out", metavar="FILE.yaml", help="the overrides file to write (default: IDENT.identified.yaml in the "
                                                       "current folder)")
    p.add_argument("--recording", metavar="PATH", help="fit this recording (MCAP, rosbag2 folder or .db3, relative to "
                                                       "the current folder) instead of the file's")
    p.add_argument("--window", metavar="FROM,TO", action="append",
                   help="fit over this window (s from the recording's first sample) instead of the file's; repeatable")
    p.add_argument("--plot", metavar="FILE.png", help="measured against simulated signals at the fit")
    p.add_argument("--verbose", "-v", action="store_true", help="say each stage of the fit as it goes")
    p.set_defaults(fn=cmd_identify)
