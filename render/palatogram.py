"""Palatograms (the paper's Fig. 11 style): the 62 electrodes of the Reading palate drawn as a grid,
filled where the tongue touches. One panel per phone midpoint, or a strip of panels over time.
matplotlib with the Agg backend (no display)."""

from __future__ import annotations

import numpy as np

from synth.errors import IntraoralError


def _panel(ax, contacts, rows, cols, title):
    """One palatogram: row 1 (front) at the top, column 1 (speaker's left) on the left."""
    ax.set_xlim(0.3, 8.7)
    ax.set_ylim(8.7, 0.3)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)
    # palate outline: narrower at the front
    ax.plot([1.5, 0.5, 0.5, 8.5, 8.5, 7.5, 1.5], [0.5, 1.5, 8.5, 8.5, 1.5, 0.5, 0.5], color="0.6", lw=0.8)
    on = np.asarray(contacts, bool)
    ax.scatter(cols[~on], rows[~on], s=36, facecolors="white", edgecolors="0.35", linewidths=0.8)
    ax.scatter(cols[on], rows[on], s=36, facecolors="black", edgecolors="black", linewidths=0.8)
    ax.set_title(title, fontsize=9)


def phone_midpoints(epg, timeline):
    """(label, frame index) at the middle of each non-pause phone of ``timeline``."""
    out = []
    times = np.asarray(epg.times_s, float)
    for p in timeline.phones:
        if p.phone == "_":
            continue
        mid = 0.5 * (p.start + p.end)
        out.append((p.phone, int(np.clip(np.searchsorted(times, mid), 0, len(times) - 1))))
    return out


def write_palatograms(path, epg, model, *, timeline=None, mode: str | None = None, max_panels: int = 48) -> None:
    """Write a PNG of palatograms to ``path`` (atomically).

    ``mode="phones"`` (default when ``timeline`` is given): one panel per phone midpoint, titled
    with the phone; ``mode="strip"``: evenly spaced frames over time (at most ``max_panels``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from synth.atomic import atomic_output

    n = len(epg.times_s)
    if n == 0:
        raise IntraoralError("no frames to draw")
    mode = mode or ("phones" if timeline is not None and timeline.phones else "strip")
    if mode == "phones":
        if timeline is None:
            raise IntraoralError("palatograms per phone need the phone timing (text input or a timeline)")
        picks = phone_midpoints(epg, timeline)[:max_panels]
        if not picks:
            picks = [("", 0)]
    elif mode == "strip":
        idx = np.unique(np.linspace(0, n - 1, min(n, max_panels)).round().astype(int))
        picks = [(f"{epg.times_s[i]:.2f} s", int(i)) for i in idx]
    else:
        raise IntraoralError(f"palatogram mode {mode!r}: expected 'phones' or 'strip'")
    ncol = min(len(picks), 8)
    nrow = (len(picks) + ncol - 1) // ncol
    fig, axes = plt.subplots(nrow, ncol, figsize=(1.35 * ncol, 1.55 * nrow), squeeze=False)
    rows = np.asarray(model.electrode_rows, float)
    cols = np.asarray(model.electrode_columns, float)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (label, i) in zip(axes.ravel(), picks):
        ax.axis("on")
        title = label if mode == "strip" else f"{label}  {epg.times_s[i]:.2f} s"
        _panel(ax, epg.contacts[i], rows, cols, title)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
