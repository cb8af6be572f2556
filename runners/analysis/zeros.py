"""The plant's zeros near a loop's band, and the crossover a right-half-plane zero allows.

The plant of a loop cut at signal u is the path from u to the loop's sensor: the nearest signal
on the loop, outside the cut's subsystem, sampled as u is, from a block that is not a pure
function of its inputs and reads only blocks at other rates: it samples the plant (in the shipped
closed loops the camera, which samples the ball; the estimator after it also reads the joints,
which would mix the actuation into what it measures). Failing such a block, the nearest that
is not pure. The lifted model from u to one element
y of that signal over the hyperperiod H (runners.linearize) is square, N samples of each, and its
invariant zeros z are the finite generalised eigenvalues of

    [A - z I   B]
    [C         D]   (singular),

less those equal to a pole of A (modes the path neither moves nor sees) and those at z = 0
(pure delays). Their continuous equivalents are s = ln(z) / H. The element y is the one with
the largest response at the crossover. A real zero s = +b in the right half-plane bounds the
gain crossover of any linear controller to about b / 2 (Skogestad and Postlethwaite,
Multivariable Feedback Control, 2nd ed., section 5.6): the lever of a wrist that turns the
plate about axes below its centre puts one at sqrt(g / L_e).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import networkx as nx
import numpy as np
import scipy.linalg

from .linearize import Lifted


@dataclass
class PlantZeros:
    sensor: str  # the plant's output element, block.port[i]
    s: np.ndarray  # continuous equivalents of the zeros near the band (rad/s), by |s|
    cap_rad_s: float  # the crossover a real RHP zero allows (b / 2), inf if none

    def as_dict(self) -> dict:
        return {"sensor": self.sensor, "cap_hz": self.cap_rad_s / (2 * math.pi),
                "zeros": [{"s": [float(z.real), float(z.imag)], "hz": abs(z) / (2 * math.pi),
                           "half_plane": "right" if z.real > 0 else "left"} for z in self.s]}


def sensor_of(sched, signal: str) -> str | None:
    """The loop's sensor signal for a cut at `signal` (module docstring), or None."""
    blocks = {b.name: b for b in sched.blocks}
    cut_block = signal.rpartition(".")[0]
    system = cut_block.rpartition(".")[0]
    G = nx.DiGraph()
    for (dst, _inp), wire in sched.wires.items():
        b = blocks.get(dst)
        if b is None:
            continue
        for out in b.outputs:
            G.add_edge(wire.signal.name, f"{dst}.{out.name}")
    if signal not in G:
        return None
    dist = nx.single_source_shortest_path_length(G, signal)
    back = nx.ancestors(G, signal)
    every = sched.every[cut_block]
    found = []
    for s, d in dist.items():
        name = s.rpartition(".")[0]
        b = blocks.get(name)
        if (b is None or s not in back or b.pure or sched.every[name] != every
                or (system and name.startswith(system + "."))):
            continue
        feeds = [w.signal.block.name for (dst, _), w in sched.wires.items() if dst == name and w.signal.block is not None]
        samples = all(sched.every[f] != every for f in feeds)  # it reads the plant at another rate only
        found.append((not samples, d, s))
    return min(found)[2] if found else None


def plant_zeros(lin: Lifted, signal: str, w_gc: float) -> PlantZeros | None:
    """The zeros of the plant `lin` (the lifted model from `signal` to its sensor, the one signal
    it measures: loop_at's `also`) with |s| within a decade of the crossover w_gc (rad/s); None
    when the sensor is not sampled as the signal is."""
    sensor = lin.measure[0]
    n, N, size = lin.A.shape[0], len(lin.times[sensor]), lin.sizes[sensor]
    if len(lin.times[signal]) != N or lin.sizes[signal] != 1:
        return None
    gains = np.abs(lin.response([w_gc])[:, 0, 0])
    i = int(np.argmax(gains))
    rows = [j * size + i for j in range(N)]
    C, D = lin.C[rows], lin.D[rows]
    M = np.block([[lin.A, lin.B], [C, D]])
    E = np.zeros_like(M)
    E[:n, :n] = np.eye(n)
    z = scipy.linalg.eigvals(M, E)
    z = z[np.isfinite(z) & (np.abs(z) > 1e-9)]
    poles = np.linalg.eigvals(lin.A) if n else np.zeros(0)
    if poles.size and z.size:
        z = z[[np.min(np.abs(poles - x)) > 1e-6 * max(1.0, abs(x)) for x in z]]
    s = np.log(z.astype(complex)) / lin.dt
    s = s[(np.abs(s) >= w_gc / 10) & (np.abs(s) <= 10 * w_gc) & (s.imag >= -1e-9)]
    s = s[np.argsort(np.abs(s))]
    rhp = [x.real for x in s if x.real > 0 and abs(x.imag) < 1e-6 * abs(x)]
    name = f"{sensor}[{i}]" if size > 1 else sensor
    return PlantZeros(name, s, min(rhp) / 2 if rhp else math.inf)
