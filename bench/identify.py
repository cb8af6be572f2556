"""How long `plateflow identify` takes on the shipped example: five parameters from a 20 s recording.

graphs/examples/identify.yaml (camera latency in frames, ball inertia and damping, servo
bandwidth, plate offset) against graphs/examples/identify_session.mcap, through the same
Session and fit the command uses, --repeats times; printed: the wall time of each (median and
best), the simulations it took, and the fit's cost in runs of the whole model on the scheduler
(one, a tick at a time, every block computed, timed in the same invocation: the unit that does
not move with the machine's speed). Target: <= 10 s on this 2-core machine.
Run: python bench/identify.py [--repeats 2]
"""

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from plateflow.graph import load_graph  # noqa: E402
from plateflow.runners.fixedrate.clock import SimClock  # noqa: E402
from plateflow.runners.fixedrate.run import run  # noqa: E402
from plateflow.runners.identify.fit import fit  # noqa: E402
from plateflow.runners.identify.session import Session  # noqa: E402
from plateflow.runners.identify.spec import load_ident  # noqa: E402
from plateflow.runners.recordings.csvfile import Replay  # noqa: E402

TARGET_S = 10.0  # issue 41


def whole_model_run(session: Session) -> float:
    """s for one run of the whole model at the file's starts on the session's inputs, on the scheduler."""
    g = load_graph(session.ident.model, session.overrides({p.name: p.start for p in session.ident.parameters}),
                   compiled=True)
    t0 = time.perf_counter()
    run(g, session.n, SimClock(g.dt), Replay(np.arange(session.n) * g.dt, session.inputs, [], 0), finish_limit=0.0)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    walls, sims, units = [], [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        session = Session(load_ident(ROOT / "graphs" / "examples" / "identify.yaml"))
        f = fit(session)
        walls.append(time.perf_counter() - t0)
        sims.append(f.evaluations)
        units.append(whole_model_run(session))
    med, unit = statistics.median(walls), statistics.median(units)
    print(f"identify graphs/examples/identify.yaml (5 parameters, 20 s recording), {args.repeats} runs: "
          f"median {med:.1f} s, best {min(walls):.1f} s (target <= {TARGET_S:g} s: "
          f"{'within' if med <= TARGET_S else 'OVER'}); {statistics.median(sims):.0f} simulations, "
          f"{med / statistics.median(sims) * 1e3:.0f} ms each (reading the recording included); "
          f"one run of the whole model on the scheduler {unit:.2f} s: the fit costs {med / unit:.1f} of them")


if __name__ == "__main__":
    main()
