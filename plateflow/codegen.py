"""Generate the per-tick code of a scheduled graph: one flat Python function per phase.

Phase k of the schedule (k = tick mod period) runs the blocks whose `every` divides k, in
execution order: each block's output() on its feedthrough inputs, then each update(). Signals
live in the slot list S (so slower blocks' outputs hold between their ticks, and any signal
can be logged); within a phase they are also locals. The functions bind every callable as a
default argument: a tick is calls and local loads, no lookups by name, no graph work.
"""

from __future__ import annotations

from .compile import Scheduled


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
    for n, b in enumerate(running):
        args = ", ".join(arg(b, p) for p in b.feedthrough_inputs())
        env[f"out{n}"] = b.output
        outs = [sched.signals[f"{b.name}.{p.name}"].slot for p in b.outputs]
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
