"""`plateflow analyze` and `plateflow sweep`: the loop's margins and poles from the linearised
graph, and its frequency response measured with sines in the simulation."""

from __future__ import annotations

import math
import os
import sys

from .options import UsageError, _number, _overrides


def _op(args):
    from plateflow.runners.analysis.linearize import operating_point

    try:
        return operating_point(args.graph, args.op, _overrides(args.set))
    except ValueError as e:
        text = str(e)
        raise UsageError(f"--op {args.op}: {text.removeprefix('operating point: ')}"
                         if text.startswith("operating point: ") else text) from None

def _pole_rows(s, n: int = 6) -> list[dict]:
    import numpy as np

    rows = []
    for p in s:
        if p.imag < -1e-9 or len(rows) == n:
            continue
        wn = abs(p)
        rows.append({"s": [float(p.real), float(p.imag)], "wn_hz": wn / (2 * np.pi),
                     "zeta": float(-p.real / wn) if wn else 1.0})
    return rows

def _sensors(op, signals) -> list:
    """Each cut's sensor signal (runners.analysis.zeros.sensor_of), None where there is none."""
    from plateflow.compile import load_scheduled
    from plateflow.runners.analysis.linearize import split_element
    from plateflow.runners.analysis.zeros import sensor_of

    sched = load_scheduled(op.path, op.overrides)
    return [sensor_of(sched, split_element(sig)[0]) for sig in signals]


def _print_zeros(lp, pz) -> None:
    import numpy as np

    if pz is None:
        print("    plant zeros            none found (no sensor on the loop at its rate)")
        return
    if not pz.s.size:
        print(f"    plant zeros            none within a decade of the crossover (to {pz.sensor})")
        return
    print(f"    plant zeros            to {pz.sensor}, within a decade of the crossover:")
    for z in pz.s:
        side = "right half-plane" if z.real > 0 else "left half-plane"
        im = f" {'+' if z.imag >= 0 else '-'} {abs(z.imag):.3f}j" if abs(z.imag) > 1e-6 * abs(z) else ""
        print(f"      s = {z.real:8.3f}{im} rad/s   ({abs(z) / (2 * np.pi):.3f} Hz, {side})")
    if np.isfinite(pz.cap_rad_s):
        over = " (above it: the zero, not the tuning, limits this loop)" if lp.w_gc > pz.cap_rad_s else ""
        print(f"    crossover cap          {pz.cap_rad_s / (2 * np.pi):.3g} Hz: half the right-half-plane zero{over}")


def cmd_analyze(args) -> int:
    """`plateflow analyze`: the loops opened at --open-at, the closed loop's poles, and the plots."""
    import json

    op = _op(args)
    signals = [x.strip() for x in args.open_at.split(",") if x.strip()]
    out, loops, zeros, cl = _analysis(args, op, signals)
    if args.json:
        print(json.dumps(out, indent=2, default=float))
    else:
        _print_analysis(args, op, out, loops, zeros, cl)
    if args.bode or args.nyquist:
        _plot_loop(args, op, loops[0])
    return 0


def _analysis(args, op, signals: list[str]):
    """(the report as a dict, the loops, each loop's plant zeros, the closed loop)."""
    import numpy as np

    from plateflow.runners.analysis import loop as analysis
    from plateflow.runners.analysis.zeros import plant_zeros

    sensors = _sensors(op, signals)
    try:
        loops = [analysis.loop_at(op, sig, also=sensor) for sig, sensor in zip(signals, sensors)]
    except ValueError as e:
        raise UsageError(str(e)) from None
    zeros = [plant_zeros(lp.also, lp.signal, lp.w_gc) if lp.also is not None and math.isfinite(lp.w_gc) else None
             for lp in loops]
    cl = analysis.closed_loop(op, cut=loops[0].lifted)  # the loop model closed again: no second linearisation
    coupling = {}
    if len(signals) > 1:
        for j, lp in enumerate(loops):
            M = analysis.mimo_loop(op, signals, [lp.w_gc])[:, :, 0]
            for i, other in enumerate(signals):
                if i != j:
                    coupling[f"{other} <- {signals[j]}"] = float(abs(M[i, j]) / abs(M[j, j]))
    out = {"graph": str(args.graph), "operating_point": op.label,
           "loops": [{**lp.as_dict(), "plant_zeros": z.as_dict() if z else None} for lp, z in zip(loops, zeros)],
           "closed_loop_stable": cl.stable, "max_abs_z": float(np.max(np.abs(cl.z))) if cl.z.size else 0.0,
           "hyperperiod_s": cl.H, "closed_loop_poles": _pole_rows(analysis.continuous_poles(cl.z, cl.H)),
           "neutral_modes": cl.neutral, "cross_coupling_at_crossover": coupling,
           "saturated": [{"block": b, "limit": why} for b, why in cl.saturated]}
    return out, loops, zeros, cl


def _print_analysis(args, op, out: dict, loops, zeros, cl) -> None:
    import numpy as np

    H = cl.H
    kind = "single-rate model" if loops[0].lifted.single_rate else f"periodic model over H = {H:g} s, fundamental response"
    print(f"{args.graph}: operating point {op.label} ({kind})")
    for lp, pz in zip(loops, zeros):
        print(f"  loop at {lp.signal} ({lp.rate_hz:g} Hz samples)")
        if np.max(np.abs(lp.response)) < 1e-12:
            print("    no feedback: nothing that the signal drives comes back to it (L = 0)")
            for b, why in cl.saturated:  # a block of slope 0 at the operating point passes nothing on
                print(f"    cut at the operating point by {b}: {why}")
            continue
        gm = "infinite" if not np.isfinite(lp.gm_db) else f"{lp.gm_db:.2f} dB at {lp.w_pc / (2 * np.pi):.3g} Hz"
        print(f"    gain margin            {gm}")
        print(f"    phase margin           {lp.pm_deg:.1f} deg at {lp.w_gc / (2 * np.pi):.3g} Hz")
        print(f"    delay margin           {lp.delay_margin_s * 1e3:.0f} ms")
        print(f"    peak sensitivity Ms    {lp.ms:.2f}")
        print(f"    closed-loop bandwidth  {lp.bandwidth_hz:.3g} Hz")
        _print_zeros(lp, pz)
    for k, v in out["cross_coupling_at_crossover"].items():
        print(f"  cross-coupling |L {k}| / |L| at crossover: {v:.3g}")
    stable = "stable" if out["closed_loop_stable"] else "UNSTABLE"
    print(f"  closed loop {stable} (max |z| = {out['max_abs_z']:.6f} over H = {H:g} s); slowest poles:")
    for p in out["closed_loop_poles"]:
        print(f"    s = {p['s'][0]:8.3f} {'+' if p['s'][1] >= 0 else '-'} {abs(p['s'][1]):7.3f}j rad/s"
              f"   (wn {p['wn_hz']:.3f} Hz, zeta {p['zeta']:.2f})")
    if cl.neutral:
        print(f"  neutral modes (|z| = 1, neither moved nor seen by the loop): {', '.join(cl.neutral)}")
    print("  limits active at the operating point: " + ("; ".join(f"{b}: {why}" for b, why in cl.saturated) or "none"))


def _plot_loop(args, op, lp) -> None:
    """--bode and --nyquist of the first loop."""
    from plateflow.runners.analysis.plots import plot_bode, plot_nyquist

    title = f"{os.path.basename(args.graph)}: loop at {lp.signal}, operating point {op.label}"  # a path would not fit
    if args.bode:
        plot_bode(lp, args.bode, title)
        print(f"bode: {args.bode}", file=sys.stderr if args.json else sys.stdout)
    if args.nyquist:
        plot_nyquist(lp, args.nyquist, title)
        print(f"nyquist: {args.nyquist}", file=sys.stderr if args.json else sys.stdout)


def cmd_sweep(args) -> int:
    import json

    import numpy as np

    from plateflow.runners.analysis import loop as analysis

    op = _op(args)
    try:
        freqs = [float(f) for f in args.freqs.split(",")]
    except ValueError:
        raise UsageError(f"--freqs {args.freqs!r}: expected comma-separated frequencies in Hz") from None

    if not freqs or not all(math.isfinite(f) and f > 0 for f in freqs):
        raise UsageError("--freqs: expected positive, finite frequencies in Hz")
    _number(args.amplitude, "--amplitude", "amplitude")
    if not 1 <= args.periods <= 1000:
        raise UsageError(f"--periods {args.periods}: expected 1 to 1000 periods")
    try:
        points = analysis.sweep(op, args.inject, freqs, args.amplitude, args.periods)
        loop = analysis.loop_at(op, args.inject)
    except analysis.FrequencyError as e:
        raise UsageError(f"--freqs {e}") from None
    except ValueError as e:
        raise UsageError(str(e)) from None
    rows = []
    for p in points:
        rows.append({"f_hz": p.f_hz, "requested_hz": p.requested_hz, "measured_db": 20 * np.log10(abs(p.measured)),
                     "measured_deg": float(np.degrees(np.angle(p.measured))),
                     "predicted_db": 20 * np.log10(abs(p.predicted)),
                     "predicted_deg": float(np.degrees(np.angle(p.predicted))),
                     "error_db": 20 * np.log10(abs(p.measured) / abs(p.predicted)),
                     "error_deg": float(np.degrees(np.angle(p.measured / p.predicted)))})
    if args.json:
        print(json.dumps({"graph": str(args.graph), "inject": args.inject, "amplitude": args.amplitude,
                          "operating_point": op.label, "points": rows}, indent=2, default=float))
    else:
        print(f"{args.graph}: sine sweep at {args.inject}, amplitude {args.amplitude:g}, from {op.label}")
        print("     f (Hz)   measured |L| (dB), phase (deg)   predicted        error")
        for r in rows:
            print(f"  {r['f_hz']:9.4f}   {r['measured_db']:8.2f} {r['measured_deg']:8.1f}"
                  f"          {r['predicted_db']:8.2f} {r['predicted_deg']:8.1f}   {r['error_db']:+.2f} dB {r['error_deg']:+.1f} deg")
        moved = [(r["requested_hz"], r["f_hz"]) for r in rows if abs(r["f_hz"] - r["requested_hz"]) > 1e-9 * r["f_hz"]]
        if moved:
            print("  moved to fit a whole number of samples in the measured periods: "
                  + ", ".join(f"{a:g} -> {b:.4f} Hz" for a, b in moved))
    if args.bode:
        from plateflow.runners.analysis.plots import plot_bode

        plot_bode(loop, args.bode, f"{os.path.basename(args.graph)}: loop at {args.inject}, operating point {op.label}", points)
        print(f"bode: {args.bode}", file=sys.stderr if args.json else sys.stdout)
    return 0


def add(command, graph_cmd) -> None:
    """This module's subcommands and their options on the `plateflow` parser."""
    p = graph_cmd("analyze", ["plateflow analyze graphs/sim_closed_loop.yaml --open-at ctl.pid_x.u --bode bode.png",
                              "plateflow analyze graphs/sim_closed_loop.yaml --open-at ctl.pid_x.u,ctl.pid_y.u --op sim:5 --json"])
    p.add_argument("--open-at", required=True, metavar="BLOCK.PORT[,BLOCK.PORT[k]]",
                   help="scalar signal(s) where the loop is opened, or one element of a vector signal "
                        "(ctl.ik.dq[3]); several: each in turn, and their coupling")
    p.add_argument("--op", default="home", help="operating point: home, or sim:T (the state after T s of simulation)")
    p.add_argument("--bode", metavar="FILE.png", help="write the Bode plot of the loop, margins marked")
    p.add_argument("--nyquist", metavar="FILE.png", help="write the Nyquist plot of the loop, with 1/Ms around -1")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")
    p.set_defaults(fn=cmd_analyze)

    p = graph_cmd("sweep", ["plateflow sweep graphs/sim_closed_loop.yaml --inject ctl.pid_x.u --freqs 0.3,0.5,1,2 --bode sweep.png"])
    p.add_argument("--inject", required=True, metavar="BLOCK.PORT", help="scalar signal the sine is added to")
    p.add_argument("--freqs", required=True, metavar="F1,F2,...", help="frequencies (Hz)")
    p.add_argument("--amplitude", type=float, default=0.005, help="sine amplitude, in the signal's unit (default 0.005)")
    p.add_argument("--periods", type=int, default=4, help="periods measured at each frequency (default 4)")
    p.add_argument("--op", default="home", help="operating point the sweep starts from: home, or sim:T")
    p.add_argument("--bode", metavar="FILE.png", help="predicted Bode plot with the measured points")
    p.add_argument("--json", action="store_true", help="print the points as JSON")
    p.set_defaults(fn=cmd_sweep)
