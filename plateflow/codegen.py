"""Generate the per-tick code of a scheduled graph: one flat Python function per phase.

Phase k of the schedule (k = tick mod period) runs the blocks whose `every` divides k, in
execution order: each block's output() on its feedthrough inputs, then each update(). Signals
live in the slot list S (so slower blocks' outputs hold between their ticks, and any signal
can be logged); within a phase they are also locals. The functions bind every callable as a
default argument: a tick is calls and local loads, no lookups by name, no graph work.

A pure block (Block.pure: outputs a function of its parameters and this tick's inputs alone)
of the same type, parameters and input signals as one before it in the phase is not called:
its outputs are that block's (the robot graph's estimator and its controller both take the
plate's kinematics from the measured joints; pinocchio runs once a tick). Outputs are never
mutated once returned, so sharing them is what fanning one signal out to two inputs does.
"""

from __future__ import annotations

import numpy as np

from .compile import Scheduled


def _frozen(value):
    """A parameter's value as something hashable and exact (arrays by dtype, shape and bytes)."""
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    return (type(value).__name__, value)


def _computes(sched: Scheduled, block) -> tuple | None:
    """What a pure block's outputs are a function of: its type, period, parameters and the
    signals on its feedthrough inputs (None for a block that is not pure)."""
    if not block.pure or block.update is not None:
        return None
    wires = tuple((w.signal.slot, w.index) for w in (sched.wires[(block.name, p)] for p in block.feedthrough_inputs()))
    key = (type(block), sched.every[block.name], tuple((p.name, _frozen(getattr(block, p.name))) for p in block.params),
           wires)
    try:
        hash(key)
    except TypeError:  # a parameter of a kind _frozen does not know: computed for itself
        return None
    return key


def _phase_source(sched: Scheduled, k: int, fn: str) -> tuple[str, dict]:
    env: dict = {"_float": float}
    lines: list[str] = []
    local: set[int] = set()

    def arg(block, port_name: str) -> str:
        w = sched.wires[(block.name, port_name)]
        j = w.signal.slot
        if j not in local:
            lines.append(f"    s{j} = S[{j}]")
            local.add(j)
        return f"s{j}" if w.index is None else f"_float(s{j}[{w.index}])"

    running = [b for b in sched.blocks if k % sched.every[b.name] == 0]
    computed: dict[tuple, tuple[str, list[int]]] = {}  # what a pure block computes -> (its name, its output slots)
    for n, b in enumerate(running):
        outs = [sched.signals[f"{b.name}.{p.name}"].slot for p in b.outputs]
        same = _computes(sched, b)
        if same in computed:
            first, slots = computed[same]
            lines.append(f"    # {b.name} ({b.type_name}): the outputs of {first}, a pure block of the same parameters "
                         "and inputs")
            lines.extend(f"    s{j} = S[{j}] = s{i}" for j, i in zip(outs, slots))
            local.update(outs)
            continue
        if same is not None:
            computed[same] = (b.name, outs)
        args = ", ".join(arg(b, p) for p in b.feedthrough_inputs())
        env[f"out{n}"] = b.output
        lines.append(f"    # {b.name} ({b.type_name})")
        if not outs:
            lines.append(f"    out{n}({args})")
            continue
        targets = ", ".join(f"s{j}" for j in outs)
        lines.append(f"    {targets} = out{n}({args})")
        lines.extend(f"    S[{j}] = s{j}" for j in outs)
        local.update(outs)
    for n, b in enumerate(running):
        if b.update is not None:
            env[f"upd{n}"] = b.update
            lines.append(f"    upd{n}({', '.join(arg(b, p.name) for p in b.inputs)})  # {b.name} update")
    params = ", ".join(["S=S"] + [f"{name}={name}" for name in env])
    src = f"def {fn}({params}):\n" + ("\n".join(lines) or "    pass") + "\n"
    return src, env


def generate(sched: Scheduled, S: list) -> tuple[list, str]:
    """The phase functions over slot list S, and their source text."""
    phases, sources = [], []
    for k in range(sched.period):
        src, env = _phase_source(sched, k, f"phase_{k}")
        env["S"] = S
        exec(compile(src, f"<plateflow {sched.flat.name} phase {k}>", "exec"), env)
        phases.append(env[f"phase_{k}"])
        sources.append(src)
    return phases, "\n".join(sources)
