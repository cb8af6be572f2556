"""Whole-process start-up of the `plateflow` command against the imports it cannot avoid.

Each command runs as a fresh process, interleaved with its baseline so that both see the same
machine load; the median of --repeats runs is printed. Targets (issue: fast start):
  plateflow --help, --version            <= 0.15 s
  plateflow check (the controller)       within 0.2 s of `python -c "import numpy, yaml, pinocchio, networkx"`
  plateflow analyze (the closed loop)    within 1.0 s of `python -c "import control"`
Every process may write and reuse bytecode caches (PYTHONDONTWRITEBYTECODE is dropped from
its environment), as in an installed wheel, whose files pip compiles when it installs them: with
the variable set, an editable checkout's modules are compiled from source on every start.
Run: python bench/startup.py [--repeats 7]
"""

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLATEFLOW = [sys.executable, "-m", "plateflow.runners.cli"]
# the console script does `from plateflow.runners.cli import main`; -m runs the same module
CASES = [
    # (label, command, baseline label, baseline command, allowed excess in s, or None: absolute)
    ("plateflow --help", PLATEFLOW + ["--help"], None, None, 0.15),
    ("plateflow --version", PLATEFLOW + ["--version"], None, None, 0.15),
    ("plateflow check graphs/ball_on_plate_pid.yaml", PLATEFLOW + ["check", "graphs/ball_on_plate_pid.yaml"],
     "import numpy, yaml, pinocchio, networkx", [sys.executable, "-c", "import numpy, yaml, pinocchio, networkx"], 0.2),
    ("plateflow analyze graphs/sim_closed_loop.yaml --open-at ctl.pid_x.u",
     PLATEFLOW + ["analyze", "graphs/sim_closed_loop.yaml", "--open-at", "ctl.pid_x.u"],
     "import control", [sys.executable, "-c", "import control"], 1.0),
]


ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def wall(cmd) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    ok = True
    for label, cmd, base_label, base_cmd, allowed in CASES:
        wall(cmd)  # warm the file cache
        runs, bases = [], []
        for _ in range(args.repeats):
            runs.append(wall(cmd))
            if base_cmd:
                bases.append(wall(base_cmd))
        t = statistics.median(runs)
        if base_cmd is None:
            good = t <= allowed
            print(f"{label:<72} {t:6.3f} s   (target <= {allowed:.2f} s)  {'ok' if good else 'MISSED'}")
        else:
            b = statistics.median(bases)
            good = t - b <= allowed
            print(f"{label:<72} {t:6.3f} s   baseline `{base_label}` {b:.3f} s: +{t - b:.3f} s "
                  f"(target <= +{allowed:.1f} s)  {'ok' if good else 'MISSED'}")
        ok &= good
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
