"""Identification from truths it was never tuned on: issue 41's acceptance, drawn at random.

Each case draws a truth (latency 1-5 frames at 30 Hz, c 0.3-1.0, damping 0-0.2 1/s, servo
bandwidth 15-150 rad/s, plate offset 0.03-0.15 m) and a camera noise seed, records a 20 s
session as docs/guides/identification.md says (`plateflow run graphs/sim_closed_loop.yaml` with
the chirp, the truth set, the carried centre, optionally 20 % dropped frames), and identifies it
with the shipped graphs/examples/identify.yaml from the model's defaults (the same Session and
fit `plateflow identify` runs). A truth whose closed loop loses the ball before 20 s (5 frames late with slow servos)
is recorded again as the guide says, the chirp's amplitude halved (0.06, 0.03, then 0.015 m), and a session
that loses it even so is fitted on the part before it fell. A case passes when the fit says it did not converge (nothing
written as identified), or when every parameter is identified with the latency exact, c within
5 %, the damping within 0.01 1/s, the bandwidth within 10 % and the offset within 2 mm; each
95 % interval's cover of its truth is counted over the fits that converged (the issue asks 19 of 20).
With --truth N every case takes truth N and draws only the camera noise: the RMS of the errors
over their sigmas, printed last, is then over independent draws (1 for exact intervals).
Run: python bench/identify_truths.py [--cases 20] [--seed 0] [--dropout 0.2] [--truth N]
"""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FRAME = 1 / 30
RANGES = {"ball.c": (0.3, 1.0), "ball.damping": (0.0, 0.2), "firmware.bandwidth": (15.0, 150.0),
          "motion.plate_offset[2]": (0.03, 0.15)}


def draw(seed: int) -> tuple[dict, int]:
    """A truth and a camera noise seed, from `seed`."""
    rng = np.random.default_rng(seed)
    truth = {"camera.latency": int(rng.integers(1, 6)) * FRAME}
    truth.update({name: float(rng.uniform(lo, hi)) for name, (lo, hi) in RANGES.items()})
    return truth, int(rng.integers(0, 1000))


AMPLITUDES = (0.06, 0.03, 0.015)  # m: the guide's chirp, then halved while the loop loses the ball


def record(truth: dict, noise_seed: int, dropout: float, path: Path, amplitude: float) -> subprocess.CompletedProcess:
    """A 20 s chirp session of the closed loop on the simulator with this truth, logged to path."""
    sets = [f"camera.latency={truth['camera.latency']!r}", "ball.inertia=custom", f"ball.c={truth['ball.c']!r}",
            f"ball.damping={truth['ball.damping']!r}", f"firmware.bandwidth={truth['firmware.bandwidth']!r}",
            f"motion.plate_offset=[0,0,{truth['motion.plate_offset[2]']!r}]", "motion.centre=carried",
            "reference.kind=chirp", f"reference.amplitude={amplitude!r}", f"camera.dropout={dropout!r}"]
    cmd = [sys.executable, "-m", "plateflow", "run", "graphs/sim_closed_loop.yaml", "--duration", "20",
           "--seed", str(noise_seed), "--signals", "q_cmd=ctl.q_target,q=firmware.q,meas=camera.meas",
           "--log", str(path)]
    for s in sets:
        cmd += ["--set", s]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def judge(truth: dict, f) -> dict:
    """What the fit said of this truth: converged?, each parameter's error and interval cover."""
    out = {"converged": not f.failed, "within": True, "covered": {}, "errors": {}}
    for e in f.estimates:
        name, v = e.parameter.name, e.value
        t = truth[name]
        if name == "camera.latency":
            ok = abs(v - t) < 1e-9
        elif name == "ball.c":
            ok = abs(v / t - 1) <= 0.05
        elif name == "ball.damping":
            ok = abs(v - t) <= 0.01
        elif name == "firmware.bandwidth":
            ok = abs(v / t - 1) <= 0.10
        else:
            ok = abs(v - t) <= 0.002
        out["errors"][name] = v - t
        out["within"] &= bool(ok and e.identified)
        if e.parameter.step is None and not f.failed:  # a fit that says it did not converge claims no interval
            out["covered"][name] = abs(v - t) <= e.half_width
            out.setdefault("z", {})[name] = (v - t) / (e.half_width / 1.959963984540054) if e.half_width > 0 else math.inf
    out["passed"] = (not out["converged"]) or out["within"]
    return out


def case(seed: int, dropout: float, folder: Path, truth_of: int | None = None) -> tuple[dict, dict, object]:
    """Record and identify one drawn truth: (truth, judge's verdict, the fit). truth_of: the
    truth drawn from that seed instead, the camera noise still from `seed`'s draw."""
    from plateflow.runners.identify.fit import fit
    from plateflow.runners.identify.session import Session
    from plateflow.runners.identify.spec import load_ident

    truth, noise_seed = draw(seed)
    if truth_of is not None:
        truth = draw(truth_of)[0]
    log = folder / f"truth{seed}_{dropout:g}.mcap"
    for amplitude in AMPLITUDES:  # the guide: a session that loses the ball is recorded again, gentler
        r = record(truth, noise_seed, dropout, log, amplitude)
        fell = re.search(r"stopped at t = (\S+) s by fell", r.stdout)
        if r.returncode != 0 and fell is None:
            raise RuntimeError(f"the recording of truth {seed} failed: {r.stdout.strip()[-400:]} {r.stderr.strip()[-400:]}")
        if fell is None:
            break
    # a rig this far from the controller's model that loses the ball even so: its session is
    # the part before the ball fell, as a lab's would be
    windows = [(0.0, float(fell.group(1)) - 0.5)] if fell else None
    f = fit(Session(load_ident(Path(__file__).resolve().parents[1] / "graphs" / "examples" / "identify.yaml",
                               recording=str(log), windows=windows)))
    verdict = judge(truth, f)
    verdict["fell"] = float(fell.group(1)) if fell else None
    verdict["amplitude"] = amplitude
    return truth, verdict, f


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0, help="the first case's seed (then +1 each)")
    ap.add_argument("--dropout", type=float, default=0.0)
    ap.add_argument("--truth", type=int, default=None, help="every case the truth of this seed, only the camera "
                    "noise drawn anew (how well the intervals are calibrated, on independent draws)")
    args = ap.parse_args()
    covered, zs = {}, {}
    passed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.seed, args.seed + args.cases):
            t0 = time.perf_counter()
            truth, v, f = case(seed, args.dropout, Path(tmp), args.truth)
            passed += v["passed"]
            for k, c in v["covered"].items():
                covered.setdefault(k, []).append(c)
                zs.setdefault(k, []).append(v["z"][k])
            print(f"seed {seed}: " + (f"chirp {v['amplitude']:g} m (the loop lost the ball at more); "
                                      if v["amplitude"] != AMPLITUDES[0] else "")
                  + (f"the loop lost the ball at {v['fell']:.1f} s, fitted before it; " if v["fell"] else "")
                  + f"{'converged' if v['converged'] else 'NOT converged'}, "
                  f"{'within' if v['within'] else 'OUTSIDE'} the issue's tolerances, {f.seconds:.0f} s fit "
                  f"({time.perf_counter() - t0:.0f} s with the recording); truth "
                  + ", ".join(f"{k} {t:.4g}" for k, t in truth.items()) + "; error "
                  + ", ".join(f"{k} {e:+.3g}" for k, e in v["errors"].items())
                  + "; error / sigma " + ", ".join(f"{k} {z:+.2f}" for k, z in v.get("z", {}).items()), flush=True)
    print(f"{passed} of {args.cases} cases pass (dropout {args.dropout:g}); 95 % intervals covering their truth: "
          + ", ".join(f"{k} {sum(c)}/{len(c)}" for k, c in covered.items())
          + "; RMS of error / sigma (1 for exact intervals) "
          + ", ".join(f"{k} {math.sqrt(np.mean(np.square(z))):.2f}" for k, z in zs.items()))


if __name__ == "__main__":
    main()
