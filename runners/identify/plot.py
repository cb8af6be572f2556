"""Measured against simulated signals at an identification's fit, as a PNG."""

from __future__ import annotations


def plot_fit(fit, path: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(fit.traces)
    fig, axes = plt.subplots(len(names), 1, figsize=(11, 3.2 * len(names)), squeeze=False)
    for a, name in zip(axes[:, 0], names):
        t, rec, sim = fit.traces[name]
        for i in range(rec.shape[1]):
            a.plot(t, rec[:, i], ".", ms=2, color=f"C{i}", label=f"{name}[{i}] measured")
            a.plot(t, sim[:, i], "-", lw=0.9, color=f"C{i}", alpha=0.8, label=f"{name}[{i}] simulated")
        a.set(xlabel="t (s)", title=f"{name} (residual RMS {fit.rms[name]:.3g})")
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=min(rec.shape[1], 6))
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=100)
    plt.close(fig)
