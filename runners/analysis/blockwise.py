"""A single-rate graph as python-control systems, one per block, joined by interconnect along its wires.

block_models() gives each block's own linear model at the operating point: the Jacobian of one
tick of its code (central differences of FD_STEP, relative) in its declared state and inputs.
interconnected() joins them with python-control's interconnect, each signal named by its YAML
wire (`pid_x.u[0]`): the graph as a python-control system, and a second route to the model
runners.analysis.linearize lifts from the whole graph's code (a test holds one to the other).
"""

from __future__ import annotations

import control
import numpy as np

from plateflow.blocks.core import Block

from .linearize import FD_STEP, OperatingPoint, Probe, pc_name


def block_models(op: OperatingPoint) -> dict[str, control.StateSpace]:
    """Each block's own linear model at the operating point: the Jacobian of one tick of its code,
    x+ = f(x, u), y = g(x, u), by central differences (step as above), as a discrete-time
    python-control system at the block's period named after the block (ctl/pid_x), with inputs
    and outputs named port[i]. Blocks with no inputs or no outputs (sources, sinks) have no
    linear part and are left out. For a single-rate graph; a multi-rate one needs the lifted
    model (a block's tick map is then not time invariant at the loop's rate)."""
    probe = Probe(op, {})
    if len(set(probe.every.values())) > 1:
        raise ValueError("the blocks run at several rates: use linearize() (the lifted periodic model)")
    probe.restore()
    probe.run(1)  # the operating-point tick: every block's inputs are in the signal slots
    models = {}
    for name, b in probe.blocks.items():
        if not b.inputs or not b.outputs:
            continue
        u0 = [np.atleast_1d(np.asarray(u, float)).ravel() for u in probe.inputs_now(name)]
        models[name] = _block_model(b, op.state.get(name, {}), u0)
    return models


def _block_model(b: Block, state: dict, u0: list[np.ndarray]) -> control.StateSpace:
    layout, at = [], 0
    for s in b.state:
        if not s.abstract:
            n = int(np.prod(b.shape_of(s))) if b.shape_of(s) else 1
            layout.append((s.name, slice(at, at + n), b.shape_of(s)))
            at += n
    x0 = np.concatenate([np.atleast_1d(np.asarray(state[s], float)).ravel() for s, _, _ in layout]) if layout \
        else np.zeros(0)
    sizes = [u.size for u in u0]
    shapes = [b.shape_of(p) for p in b.inputs]
    ft = b.feedthrough_inputs()

    def tick(x, u):
        b.set_state(state)
        for s, sl, shape in layout:
            setattr(b, s, float(x[sl][0]) if shape == () else x[sl].reshape(shape).copy())
        parts = np.split(u, np.cumsum(sizes)[:-1]) if sizes else []
        ins = {p.name: (float(v[0]) if sh == () else v.reshape(sh)) for p, v, sh in zip(b.inputs, parts, shapes)}
        out = b.output(*[ins[n] for n in ft])
        y = np.concatenate([np.atleast_1d(np.asarray(o, float)).ravel() for o in (out if len(b.outputs) > 1 else [out])])
        if b.update is not None:
            b.update(*[ins[p.name] for p in b.inputs])
        xn = np.concatenate([np.atleast_1d(np.asarray(getattr(b, s), float)).ravel() for s, _, _ in layout]) \
            if layout else np.zeros(0)
        return xn, y

    u = np.concatenate(u0) if u0 else np.zeros(0)
    _, y0 = tick(x0, u)
    A, B = np.zeros((x0.size, x0.size)), np.zeros((x0.size, u.size))
    C, D = np.zeros((y0.size, x0.size)), np.zeros((y0.size, u.size))
    for M, N, base, other, is_x in ((A, C, x0, u, True), (B, D, u, x0, False)):
        for i in range(base.size):
            h = FD_STEP * max(1.0, abs(base[i]))
            e = np.zeros(base.size)
            e[i] = h
            (xp, yp), (xm, ym) = ((tick(base + e, other), tick(base - e, other)) if is_x
                                  else (tick(other, base + e), tick(other, base - e)))
            M[:, i], N[:, i] = (xp - xm) / (2 * h), (yp - ym) / (2 * h)
    b.set_state(state)
    ins = [f"{p.name}[{i}]" for p, n in zip(b.inputs, sizes) for i in range(n)]
    outs = [f"{p.name}[{i}]" for p in b.outputs for i in range(max(1, int(np.prod(b.shape_of(p)))))]
    return control.ss(A, B, C, D, b.dt, inputs=ins, outputs=outs,
                      states=[f"{s}[{i}]" for s, sl, _ in layout for i in range(sl.stop - sl.start)], name=pc_name(b.name))


def interconnected(op: OperatingPoint, open_at: str | None = None, inputs: list[str] = (),
                   outputs: list[str] = ()) -> control.InterconnectedSystem:
    """The blocks' models joined by the graph's wires with python-control's interconnect: the
    graph as a python-control system, signals named by their YAML names (ctl/pid_x/u[0]).
    open_at cuts the loop at that signal: its consumers are fed by an external input of the
    same name and the signal as computed is an output (L is minus this system)."""
    models = block_models(op)
    wires = Probe(op, {}).graph.sched.wires
    feeds: dict[tuple[str, int], list[str]] = {}  # source element -> destination specs
    connections = []
    for (dst, port), w in wires.items():
        if dst not in models or w.signal.block is None or w.signal.block.name not in models:
            continue
        src_block, src_port = w.signal.name.rsplit(".", 1)
        n = sum(1 for lab in models[dst].input_labels if lab.startswith(port + "["))
        for i in range(n):
            j = w.index if w.index is not None else i
            spec_in, spec_out = f"{pc_name(dst)}.{port}[{i}]", f"{pc_name(src_block)}.{src_port}[{j}]"
            feeds.setdefault((w.signal.name, j), []).append(spec_in)
            if w.signal.name != open_at:
                connections.append([spec_in, spec_out])
    inplist, outlist, in_names, out_names = [], [], [], []
    for s in ([open_at] if open_at else []) + list(inputs):
        elems = sorted(j for (sig, j) in feeds if sig == s)
        for j in elems:
            inplist.append(feeds[(s, j)])
            in_names.append(f"{pc_name(s)}[{j}]")
    for s in ([open_at] if open_at else []) + list(outputs):
        blk, port = s.rsplit(".", 1)
        if blk not in models:
            raise ValueError(f"{s}: not an output of a block with a linear part")
        for lab in models[blk].output_labels:
            if lab.startswith(port + "["):
                outlist.append(f"{pc_name(blk)}.{lab}")
                out_names.append(f"{pc_name(blk)}/{lab}")
    return control.interconnect(list(models.values()), connections=connections, inplist=inplist, outlist=outlist,
                                inputs=in_names, outputs=out_names, check_unused=False)
