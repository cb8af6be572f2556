"""A study's results summarised and drawn.

summary(): the provenance and the failures' reasons (counted); per scenario and parameter set
(cell), the runs, the failure rate (status not ok) and, for each metric, the mean, the 95th
percentile and the worst (the largest: every metric is a cost; a step that never settled has
an infinite settling time, shown as never) over the seeds, with the cell's margins when the
study has them; for a Monte Carlo study (random or lhs) also each metric's p5 / p50 / p95 over
every run and the failure rate with its Wilson 95 % interval. Lengths in mm, tilts in degrees.
Only the rows of the study as it is now count (study.provenance).
plot(): each metric against each varied parameter (the runs as dots; for a grid the cell means
as a line, for samples a binned-median trend); a heatmap of each metric's mean for a grid over
two parameters; histograms for a Monte Carlo study.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .model import Study
from .store import Store

SCALE = {"_m": (1e3, "mm"), "_rad": (180 / math.pi, "deg")}


def _scaled(metric: str) -> tuple[float, str, str]:
    for suffix, (k, unit) in SCALE.items():
        if metric.endswith(suffix):
            return k, unit, metric[: -len(suffix)]
    return 1.0, "", metric


def _columns(study: Study, store: Store) -> dict[str, np.ndarray] | None:
    """The stored rows of the study as it is now: per (cell, scenario, seed) the newest row whose
    provenance matches (older and stale rows are left out; `stale` counts them), every metric
    of the study as a column (NaN where a row lacks it), and the cells' current margins."""
    from .provenance import PARTS

    t = store.runs()
    if t is None:
        return None
    raw = {name: t.column(name).to_pylist() for name in t.column_names}
    n = t.num_rows
    now = {(Study.key(c), sc.name): study.provenance(c, sc) for c in study.cells for sc in study.scenarios}
    keep: dict[tuple, int] = {}
    for i in range(n):
        key = (raw["cell"][i], raw["scenario"][i])
        want = now.get(key)
        if want is not None and all(raw.get(p, [None] * n)[i] == want[p] for p in PARTS):
            keep[key + (raw["seed"][i],)] = i
    rows = sorted(keep.values())
    cols = {name: np.array([v[i] for i in rows], dtype=object) for name, v in raw.items()}
    for m in study.metrics:
        cols.setdefault(m, np.full(len(rows), math.nan, dtype=object))
    cols["_stale"] = n - len(rows)
    m = store.margins()
    if m is not None:
        cells = {Study.key(c): c for c in study.cells}
        prov = m.column("prov_margins").to_pylist() if "prov_margins" in m.column_names else [None] * m.num_rows
        by = {c: i for i, (c, p) in enumerate(zip(m.column("cell").to_pylist(), prov))
              if c in cells and p == study.margins_provenance(cells[c])}
        for name in ("phase_margin_deg", "gain_margin_db", "peak_sensitivity"):
            vals = m.column(name).to_pylist()
            cols[name] = np.array([vals[by[c]] if c in by else math.nan for c in cols["cell"]], dtype=object)
    return cols


def failed_rows(study: Study, out) -> int:
    """How many of the study's current rows did not end ok."""
    cols = _columns(study, Store(out))
    return 0 if cols is None else int((cols["status"] != "ok").sum())


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a proportion k / n (95 % by default): (low, high)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _pooled(study: Study, cols: dict, sel, metrics) -> list[str]:
    """Monte Carlo lines of one scenario: each metric's p5 / p50 / p95 over every run, and the
    failure rate with its Wilson 95 % interval."""
    n = int(sel.sum())
    k = int((cols["status"][sel] != "ok").sum())
    lo, hi = wilson(k, n)
    out = [f"  pooled over {n} runs ({len(study.cells)} samples x {study.seeds} seeds): failure rate {k}/{n} = "
           f"{100 * k / max(n, 1):.1f} % (Wilson 95 %: {100 * lo:.1f} - {100 * hi:.1f} %)"]
    for m in metrics:
        scale, unit, short = _scaled(m)
        v = np.array(cols[m][sel], float) * scale
        v = v[~np.isnan(v)]  # a step that never settled stays in, infinite: it is the worst run, not a missing one
        if v.size:
            p5, p50, p95 = np.percentile(v, [5, 50, 95], method="inverted_cdf")
            never = int(np.isinf(v).sum())
            out.append(f"  {short}{' (' + unit + ')' if unit else ''}: p5 {_value(p5)}, p50 {_value(p50)}, p95 {_value(p95)}"
                       + (f" ({never} of {v.size} runs never)" if never else ""))
    return out


def _value(x: float) -> str:
    return "never" if math.isinf(x) else f"{x:.3g}"


def _failures(cols: dict) -> list[str]:
    """The reasons of the failed rows, counted, most common first."""
    reasons: dict[str, int] = {}
    for st in cols["status"]:
        if st != "ok":
            reason = "left the plate" if str(st).startswith("left the plate") else str(st)
            reasons[reason] = reasons.get(reason, 0) + 1
    return [f"  {n} x {r}" for r, n in sorted(reasons.items(), key=lambda x: -x[1])]


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def summary(study: Study, out) -> str:
    cols = _columns(study, Store(out))
    if cols is None:
        return f"{out}: no runs yet"
    labels = [v.label for v in study.vary]
    lines = []
    n_rows = len(cols["cell"])
    ok = cols["status"] == "ok"
    from plateflow import __version__

    from .provenance import graph_digest

    lines.append(f"{study.path}: {n_rows} runs of {study.runs} in {out} ({int(ok.sum())} ok)")
    lines.append(f"provenance: graph {graph_digest(study.files, study.graph)} ({', '.join(Path(f).name for f in study.files)}), "
                 f"plateflow {__version__}" + (f"; {cols['_stale']} stored rows of earlier inputs left out"
                                               if cols["_stale"] else ""))
    if not ok.all():
        lines.append(f"failed: {int((~ok).sum())} runs")
        lines += _failures(cols)
    for sc in study.scenarios:
        sel_sc = cols["scenario"] == sc.name
        head = labels + ["runs", "failed"]
        metrics = [m for m in study.metrics if m != "duration_s"]
        for m in metrics:
            k, unit, short = _scaled(m)
            head.append(f"{short}{' (' + unit + ')' if unit else ''} mean/p95/worst")
        margins = [m for m in ("phase_margin_deg", "gain_margin_db", "peak_sensitivity") if m in cols]
        head += [{"phase_margin_deg": "PM deg", "gain_margin_db": "GM dB", "peak_sensitivity": "Ms"}[m] for m in margins]
        rows = []
        for cell in study.cells:
            key = Study.key(cell)
            sel = sel_sc & (cols["cell"] == key)
            n = int(sel.sum())
            if not n:
                continue
            failed = float(np.mean(cols["status"][sel] != "ok"))
            row = [_fmt(cell[lab]) for lab in labels] + [str(n), f"{100 * failed:.0f} %"]
            for m in metrics:
                k = _scaled(m)[0]
                v = np.array(cols[m][sel], float) * k
                v = v[~np.isnan(v)]
                row.append("-" if not v.size else " / ".join(
                    _value(x) for x in (v.mean(), np.percentile(v, 95, method="inverted_cdf"), v.max())))
            for m in margins:
                row.append(f"{float(cols[m][sel][0]):.3g}")
            rows.append(row)
        if not rows:
            continue
        keep = [i for i in range(len(head)) if i < len(labels) + 2 or any(r[i] != "-" for r in rows)]  # the scenario's metrics
        head, rows = [head[i] for i in keep], [[r[i] for i in keep] for r in rows]
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        lines.append(f"\nscenario {sc.name} ({sc.duration:g} s; {', '.join(f'{k}={v}' for k, v in sc.overrides.items()) or 'as the graph'})")
        lines.append("  ".join(h.ljust(w) for h, w in zip(head, widths)))
        lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
        if study.sampling != "grid":
            lines += _pooled(study, cols, sel_sc, metrics)
    return "\n".join(lines)


def plot(study: Study, out, folder) -> list[Path]:
    """PNG files in `folder`: per scenario and metric, the metric against each varied parameter, a
    heatmap for a two-parameter grid, a histogram for a Monte Carlo study."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = _columns(study, Store(out))
    if cols is None:
        return []
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    metrics = [m for m in study.metrics if m != "duration_s"]
    for sc in study.scenarios:
        sel_sc = cols["scenario"] == sc.name
        if not sel_sc.any():
            continue
        for m in metrics:
            k, unit, short = _scaled(m)
            y = np.array(cols[m][sel_sc], float) * k
            if not np.isfinite(y).any():
                continue
            panels = len(study.vary) + (1 if study.sampling != "grid" else 0) + (1 if _is_2d_grid(study) else 0)
            fig, axes = plt.subplots(1, max(panels, 1), figsize=(4.5 * max(panels, 1), 3.8), squeeze=False)
            ax = iter(axes.flat)
            for v in study.vary:
                a = next(ax)
                x = cols[v.label][sel_sc]
                numeric = all(isinstance(e, (int, float)) for e in x)
                xs = np.array(x, float) if numeric else np.array([str(e) for e in x])
                levels = sorted(set(xs.tolist()))
                pos = {lv: i for i, lv in enumerate(levels)}
                xp = xs if numeric else np.array([pos[e] for e in xs], float)
                a.plot(xp, y, ".", alpha=0.4, color="C0", label="runs")
                if study.sampling != "grid" and numeric:  # samples: a trend, the median of ten quantile bins
                    ok_ = np.isfinite(y)
                    edges = np.unique(np.quantile(xp[ok_], np.linspace(0, 1, 11))) if ok_.sum() >= 10 else []
                    mids, meds = [], []
                    for lo_, hi_ in zip(edges[:-1], edges[1:]):
                        b = ok_ & (xp >= lo_) & (xp <= hi_)
                        if b.any():
                            mids.append(float(np.median(xp[b])))
                            meds.append(float(np.median(y[b])))
                    if mids:
                        a.plot(mids, meds, "-", color="C1", label="trend (binned median)")
                    a.legend(fontsize=7)
                elif len(levels) <= 50:
                    means = [_mean(y[xs == lv]) for lv in levels]
                    a.plot(levels if numeric else range(len(levels)), means, "-o", color="C1", ms=3, label="mean")
                    a.legend(fontsize=7)
                if not numeric:
                    a.set_xticks(range(len(levels)), levels)
                a.set(xlabel=v.label, ylabel=f"{short} ({unit})" if unit else short)
                a.grid(alpha=0.3)
            if _is_2d_grid(study):
                a = next(ax)
                v1, v2 = study.vary
                g1, g2 = v1.discrete, v2.discrete
                Z = np.full((len(g2), len(g1)), np.nan)
                for i, a1 in enumerate(g1):
                    for j, a2 in enumerate(g2):
                        s = sel_sc & (cols[v1.label] == a1) & (cols[v2.label] == a2)
                        if s.any():
                            Z[j, i] = _mean(np.array(cols[m][s], float) * k)
                im = a.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
                a.set_xticks(range(len(g1)), [_fmt(x) for x in g1], fontsize=7)
                a.set_yticks(range(len(g2)), [_fmt(x) for x in g2], fontsize=7)
                a.set(xlabel=v1.label, ylabel=v2.label, title=f"mean {short}")
                fig.colorbar(im, ax=a)
            if study.sampling != "grid":
                a = next(ax)
                a.hist(y[np.isfinite(y)], bins=30, color="C2")
                a.set(xlabel=f"{short} ({unit})" if unit else short, ylabel="runs", title="distribution")
            fig.suptitle(f"{study.path.name}: {sc.name}, {short}", fontsize=10)
            fig.tight_layout()
            path = folder / f"{study.path.stem}_{sc.name}_{short}.png"
            fig.savefig(path, dpi=90)
            plt.close(fig)
            written.append(path)
    return written


def _mean(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


def _is_2d_grid(study: Study) -> bool:
    return study.sampling == "grid" and len(study.vary) == 2
