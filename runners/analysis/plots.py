"""Plots of the loop analysis: Bode (with sine-sweep points) and Nyquist of the loop L."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_bode(loop, path: str, title: str, sweep_points=()) -> None:
    """|L| (dB) and phase (deg) against frequency (Hz), margins marked, sweep points overlaid."""
    f = loop.omega / (2 * math.pi)
    L = loop.response
    fig, (am, ap) = plt.subplots(2, 1, figsize=(9, 7.5), sharex=True)
    am.semilogx(f, 20 * np.log10(np.abs(L)), label="predicted (linearised graph)")
    ap.semilogx(f, np.degrees(np.unwrap(np.angle(L))), label="predicted (linearised graph)")
    if sweep_points:
        fs = [p.f_hz for p in sweep_points]
        m = [p.measured for p in sweep_points]
        am.semilogx(fs, [20 * np.log10(abs(v)) for v in m], "o", color="C3", label="sine sweep (nonlinear simulation)")
        unwrapped = np.degrees(np.unwrap(np.angle(L)))
        ph = []
        for p in sweep_points:
            ref = np.interp(p.f_hz, f, unwrapped)
            d = math.degrees(np.angle(p.measured)) - ref
            ph.append(ref + (d + 180) % 360 - 180)
        ap.semilogx(fs, ph, "o", color="C3", label="sine sweep (nonlinear simulation)")
    am.axhline(0, color="0.5", lw=0.8)
    ap.axhline(-180, color="0.5", lw=0.8)
    if np.isfinite(loop.w_gc):
        fc = loop.w_gc / (2 * math.pi)
        am.axvline(fc, color="C2", lw=0.8, ls="--")
        ap.axvline(fc, color="C2", lw=0.8, ls="--", label=f"PM {loop.pm_deg:.1f} deg at {fc:.3g} Hz")
    if np.isfinite(loop.w_pc) and loop.w_pc > 0:
        fp = loop.w_pc / (2 * math.pi)
        am.axvline(fp, color="C1", lw=0.8, ls="--", label=f"GM {loop.gm_db:.1f} dB at {fp:.3g} Hz")
    am.set(ylabel="|L| (dB)", title=title)
    ap.set(xlabel="frequency (Hz)", ylabel="phase of L (deg)")
    for a in (am, ap):
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_nyquist(loop, path: str, title: str) -> None:
    """L(j w) for w from the grid's lowest frequency to Nyquist, with the unit circle and -1."""
    L = loop.response
    fig, a = plt.subplots(figsize=(7, 7))
    a.plot(L.real, L.imag, label="L(j w), w > 0")
    a.plot(L.real, -L.imag, ls=":", color="C0", lw=0.8, label="w < 0")
    t = np.linspace(0, 2 * np.pi, 400)
    a.plot(np.cos(t), np.sin(t), color="0.6", lw=0.8, label="unit circle")
    a.plot([-1], [0], "x", color="C3", ms=10, label="-1")
    r = 1 / loop.ms
    a.plot(-1 + r * np.cos(t), r * np.sin(t), color="C3", lw=0.8, ls="--", label=f"1 / Ms = {r:.2f}")
    lim = 3.0
    a.set(xlim=(-lim, lim), ylim=(-lim, lim), xlabel="Re L", ylabel="Im L", title=title)
    a.set_aspect("equal")
    a.grid(alpha=0.3)
    a.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
