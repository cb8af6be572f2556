"""The safety gate alone: a tick of the Python gate against the compiled one, interleaved.

Two gates (send_clock: nominal) balance the same slowly moving target at 30 Hz and 500 Hz, each
measured joint a little noise off its own last command, so every tick runs the tracking
supervision, the bounded step and the tilt bound. Per tick, the two run one after the other on
the same inputs; printed: the median us a tick of each and their ratio, and whether their
commands were equal throughout (they must be, bit for bit).
Run: python bench/gate.py [--ticks 6000]
"""

import argparse
import logging
import time

import numpy as np

from plateflow.blocks.control.kinematics import Q_HOME
from plateflow.registry import block_class


def gates(dt: float) -> list:
    out = []
    for compiled in (False, True):
        g = block_class("safety_gate")("gate", dt, send_clock="nominal")
        g.compiled = compiled
        g.configure()
        g.reset()
        out.append(g)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=6000)
    args = ap.parse_args()
    logging.disable(logging.WARNING)  # the gates' start lines
    home, rng = np.array(Q_HOME), np.random.default_rng(0)
    print("safety gate per tick, Python against compiled (interleaved, the first sixth left out)")
    for rate in (30.0, 500.0):
        dt = 1.0 / rate
        py, jit = gates(dt)
        took = np.zeros((args.ticks, 2))
        same = True
        for k in range(args.ticks):
            target = home + 0.01 * np.sin(0.5 * k * dt) * np.array([0, 0, 0, 1, 1, 0.0])
            noise = rng.normal(0.0, 1e-4, 6)
            outs = []
            for i, g in enumerate((py, jit)):
                q = g.last + noise
                t0 = time.perf_counter()
                outs.append(g.output(target, q, 0.002, 0.01, 7.0, 1.0, 1.0, 1.0)[0])
                took[k, i] = time.perf_counter() - t0
            same = same and np.array_equal(outs[0], outs[1])
        a, b = np.median(took[args.ticks // 6:], axis=0) * 1e6
        print(f"  {rate:5g} Hz: Python {a:6.1f} us, compiled {b:6.1f} us, ratio {b / a:.2f}; "
              f"balancing at the end: {py.mode_ == 1.0 and jit.mode_ == 1.0}; the same commands: {same}")


if __name__ == "__main__":
    main()
