"""The closed-loop figures of the README: every shipped scenario on every shipped loop, over camera seeds.

Prints median / worst over the seeds of the scenario metrics (plateflow.runners.ballplate.scenario), as a
Markdown table. About 90 s on one core here, the runs one after another. Run: python bench/scenarios.py [--seeds 5]
"""

import argparse
import math
import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from plateflow.runners.ballplate.scenario import simulate  # noqa: E402

LOOPS = (("PID, 30 Hz controller and camera", "graphs/sim_closed_loop.yaml"),
         ("PID + feed-forward, 30 Hz, smooth step and square", "graphs/sim_closed_loop_ff.yaml"),
         ("PID, 100 Hz controller, 60 Hz camera", "graphs/sim_closed_loop_100hz.yaml"),
         ("the pipeline as specified (wrist IK), kp 0.5, kd 0.4, 30 Hz", "graphs/sim_closed_loop_seed.yaml"))
CIRCLE = {"reference.kind": "circle", "reference.amplitude": 0.08, "reference.period": 10.0}


def scores(path: str, seconds: float, overrides: dict) -> dict:
    return simulate(ROOT / path, seconds, overrides)[1].scores()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    rows: dict[str, list[str]] = {}

    def add(label, runs, key, scale=1.0, fmt="{:.2f}", unit=""):
        vals = [r[key] * scale for r in runs]
        worst = max(vals, key=lambda v: math.inf if math.isnan(v) else v)
        rows.setdefault(label, []).append(f"{fmt.format(statistics.median(vals))} / {fmt.format(worst)}{unit}")

    for _, path in LOOPS:
        seeds = range(args.seeds)
        step = [scores(path, 10.0, {"camera.seed": s}) for s in seeds]
        circle = [scores(path, 30.0, {**CIRCLE, "camera.seed": s}) for s in seeds]
        add("0.10 m step: 2 % settling", step, "settling_s", unit=" s")
        add("0.10 m step: overshoot", step, "overshoot_pct", fmt="{:.1f}", unit=" %")
        add("0.10 m step: steady-state error", step, "steady_state_error_m", 1e3, unit=" mm")
        add("0.10 m step: largest tilt", step, "max_tilt_rad", 180 / math.pi, fmt="{:.1f}", unit=" deg")
        add("0.10 m step: largest joint speed", step, "max_joint_speed_rad_s", unit=" rad/s")
        add("circle r 0.08 m, T 10 s: RMS after lap 1", circle, "rms_error_m", 1e3, unit=" mm")
        add("circle r 0.08 m, T 10 s: max after lap 1", circle, "max_error_m", 1e3, unit=" mm")
        on = all(r["on_plate"] for r in step + circle)
        for kind in ("hold", "figure8", "square"):
            runs = [scores(path, 30.0, {"reference.kind": kind, "camera.seed": s}) for s in seeds]
            label = "hold at the centre" if kind == "hold" else f"{kind} A 0.10 m, T 10 s"
            add(f"{label}: RMS", runs, "rms_error_m", 1e3, unit=" mm")
            add(f"{label}: max", runs, "max_error_m", 1e3, unit=" mm")
            on = on and all(r["on_plate"] for r in runs)
        rows.setdefault("ball on the 0.30 m plate", []).append("every run" if on else "NOT every run")
    print(f"median / worst over camera seeds 0-{args.seeds - 1}")
    print("| scenario | " + " | ".join(label for label, _ in LOOPS) + " |")
    print("|---|" + "---|" * len(LOOPS))
    for label, cells in rows.items():
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
