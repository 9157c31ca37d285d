"""Figures of the results (matplotlib, Agg backend: files only, no display needed)."""

from __future__ import annotations

from pathlib import Path


def plot_fig2(summary: dict, path: str | Path, *, model: str, title: str | None = None) -> Path:
    """Draw Fig. 2 from ``fig2.fig2_summary(...)`` into ``path`` (PNG).

    Each method: its mean gain curve over the generations and, where there are two or more
    experiments, its band (the summary's ``band``); the threshold as a dashed line; a filled
    marker on it at the paper's generations (108.5 / 56.2; written at the right edge
    when it lies beyond our last generation); hollow ones where ours do (diamond: the
    per-experiment average, the paper's measure; circle: the mean curve's crossing). ``model``
    names what made the numbers (``physics``, ``quasi-static``, ...) and goes into the title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    threshold = summary["threshold"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    last = max(len(s["mean_curve"]) for s in summary["methods"].values())
    lowest, beyond = threshold, 0
    for i, (method, s) in enumerate(summary["methods"].items()):
        colour = f"C{i}"  # fixed per method: the same colours in every figure
        gens = list(range(1, len(s["mean_curve"]) + 1))
        lowest = min(lowest, min(s["mean_curve"]))
        ax.plot(gens, s["mean_curve"], marker="o", ms=2.5, lw=1.4, color=colour,
                label=f"{method} (mean of {s['experiments']})")
        if s["band"] is not None:
            ax.fill_between(gens, s["band"]["low"], s["band"]["high"], color=colour, alpha=0.2, lw=0)
            lowest = min(lowest, min(s["band"]["low"]))
        if s["mean_curve_first_above"] is not None:  # ours: where the mean curve crosses
            ax.plot([s["mean_curve_first_above"]], [threshold], "o", color=colour, mfc="none", ms=8, mew=1.5)
        ours = s["first_above_mean"]["estimate"]  # ours: the per-experiment mean, the paper's measure
        if ours is not None and s["reached"]:
            ax.plot([ours], [threshold], "D", color=colour, mfc="none", ms=7, mew=1.5)
        paper = summary.get("paper", {}).get(method, {}).get("paper")
        if paper is not None and paper <= last:
            ax.plot([paper], [threshold], "v", color=colour, ms=8)
        elif paper is not None:  # off the axis: said in words at the right edge
            ax.annotate(f"paper {method}: {paper:g} \u2192", (last, threshold), xytext=(-4, -3 - 10 * beyond),
                        textcoords="offset points", ha="right", va="top", fontsize=7, color=colour)
            beyond += 1
    ax.axhline(threshold, color="grey", ls="--", lw=1, label=f"gain {threshold:g}")
    for marker, filled, text in (("v", True, "paper: average first generation above"),
                                 ("D", False, "ours: average first generation above"),
                                 ("o", False, "ours: mean curve first above")):
        ax.plot([], [], marker, color="black", mfc="black" if filled else "none", ms=6, ls="none", label=text)
    ax.set_xlim(0.5, last + 0.5)
    ax.set_ylim(min(lowest - 2.0, 30.0), threshold + 4.0)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("generation")
    ax.set_ylabel("average gain (paper units, max 40)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    band = "shaded: " + summary.get("band", "95% band")
    ax.set_title(title or f"Average gain over the generations, {model} model (cf. the paper's Fig. 2)\n{band}",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
