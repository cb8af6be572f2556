"""How long `plateflow identify` takes on the shipped example: five parameters from a 20 s recording.

graphs/examples/identify.yaml (camera latency in frames, ball inertia and damping, servo
bandwidth, plate offset) against graphs/examples/identify_session.mcap, through the same
Session and fit the command uses, --repeats times; printed: the wall time of each (median and
best), the simulations it took and the time per simulation. Target: <= 10 s on this 2-core
machine.
Run: python bench/identify.py [--repeats 2]
"""

import argparse
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from plateflow.runners.identify.fit import fit  # noqa: E402
from plateflow.runners.identify.session import Session  # noqa: E402
from plateflow.runners.identify.spec import load_ident  # noqa: E402

TARGET_S = 10.0  # issue 41


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    walls, sims = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        f = fit(Session(load_ident(ROOT / "graphs" / "examples" / "identify.yaml")))
        walls.append(time.perf_counter() - t0)
        sims.append(f.evaluations)
    med = statistics.median(walls)
    print(f"identify graphs/examples/identify.yaml (5 parameters, 20 s recording), {args.repeats} runs: "
          f"median {med:.1f} s, best {min(walls):.1f} s (target <= {TARGET_S:g} s: "
          f"{'within' if med <= TARGET_S else 'OVER'}); {statistics.median(sims):.0f} simulations, "
          f"{med / statistics.median(sims) * 1e3:.0f} ms each (reading the recording included)")


if __name__ == "__main__":
    main()
