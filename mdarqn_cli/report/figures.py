"""The report's figures (matplotlib, Agg backend): per-day curves of a campaign, Table I bars and Fig. 5.

Every figure has a title, labelled axes with units (ratios are shares in [0, 1], days are campaign days),
and a legend; missing values (days not yet done, ratios of zero cases) are left out, never drawn as 0.
Each function writes one PNG and returns its path, or None when there is nothing to draw yet.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from mdarqn_cli.constants import ACTION_LETTERS, ACTIONS  # noqa: E402
from mdarqn_cli.report.paper import TABLE1_METRICS, real_robot_day  # noqa: E402
from mdarqn_cli.report.rundata import RunData  # noqa: E402
from mdarqn_cli.report.tables import METRIC_NAMES, Variant, last_metrics, mean_std, paper_values  # noqa: E402

DPI = 100
ACTION_COLOURS = ("#9e9e9e", "#1f77b4", "#ff7f0e", "#2ca02c")
STREAM_STYLE = {"gray": ("#444444", "o"), "depth": ("#1f77b4", "s")}


def _points(xs: list[int], ys: list[float | None]) -> tuple[list[int], list[float]]:
    pairs = [(x, y) for x, y in zip(xs, ys, strict=True) if y is not None]
    return [p[0] for p in pairs], [p[1] for p in pairs]


def _day_axis(ax, n_days: int) -> None:
    ax.set_xlabel("campaign day")
    ax.set_xlim(0.5, n_days + 0.5)
    ax.set_xticks(range(1, n_days + 1))
    ax.grid(alpha=0.3)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def collection_figure(run: RunData, path: Path) -> Path | None:
    """Handshake success ratio per day, simulation vs the real robot; and the simulated action mix."""
    days = [d.day for d in run.days]
    n = len(days)
    sim = [d.collect_ratio for d in run.days]
    real = [(r.success_ratio if (r := real_robot_day(d)) else None) for d in days]
    explore = [d.exploration_rate for d in run.days]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.8))
    x, y = _points(days, sim)
    a.plot(x, y, "o-", color="#d62728", label="simulation (this campaign)")
    x, y = _points(days, real)
    a.plot(x, y, "s--", color="#555555", label="real robot (paper)")
    a.set_ylim(-0.03, 1.03)
    a.set_ylabel("successful / (successful + failed)")
    a.set_title("Handshake success ratio per day")
    _day_axis(a, n)
    a.legend(fontsize=8, loc="upper left")
    bottoms = [0.0] * n
    for k, name in enumerate(ACTIONS):
        shares = []
        for d in run.days:
            acts = (d.collect or {}).get("actions")
            shares.append(acts[k] / sum(acts) if acts and sum(acts) else 0.0)
        b.bar(days, shares, bottom=bottoms, color=ACTION_COLOURS[k], label=f"{ACTION_LETTERS[k]} {name}", width=0.7)
        bottoms = [u + v for u, v in zip(bottoms, shares, strict=True)]
    x, y = _points(days, explore)
    b.plot(x, y, "D-", color="black", label="exploration rate")
    b.set_ylim(0, 1.0)
    b.set_ylabel("share of the day's steps")
    b.set_title("Actions chosen and exploration per day (simulation)")
    _day_axis(b, n)
    b.legend(fontsize=8, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    if not any(d.collect for d in run.days):
        b.text(0.5, 0.5, "no day collected yet", ha="center", va="center", transform=b.transAxes)
    return _save(fig, path)


def learning_figure(run: RunData, path: Path) -> Path | None:
    """TD loss and mean max-Q per day (day means, markers) and per update (thin line), per stream."""
    if not any(d.learn for d in run.days):
        return None
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, key, title in ((axes[0], "td_loss", "TD loss (Huber, eq. 1)"),
                           (axes[1], "mean_max_q", "Mean max-Q of the online network")):
        for m in run.streams:
            colour, marker = STREAM_STYLE.get(m, ("#2ca02c", "^"))
            ux, uy = [], []
            for d in run.days:
                curve = [r[m][key] for r in d.learn_curve if isinstance(r.get(m), dict) and key in r[m]]
                ux += [d.day - 0.5 + (i + 0.5) / len(curve) for i in range(len(curve))]
                uy += curve
            if ux:
                ax.plot(ux, uy, "-", color=colour, alpha=0.25, linewidth=0.8, label=f"{m}: per update")
            x, y = _points([d.day for d in run.days], [(d.learn or {}).get(m, {}).get(key) for d in run.days])
            ax.plot(x, y, marker + "-", color=colour, label=f"{m}: day mean")
        ax.set_title(title)
        ax.set_ylabel("TD loss (reward units)" if key == "td_loss" else "Q-value (reward units)")
        _day_axis(ax, len(run.days))
        ax.legend(fontsize=8)
    return _save(fig, path)


def evaluation_figure(run: RunData, path: Path, refs: dict[str, float] | None = None) -> Path | None:
    """Accuracy, TPR, FPR (test set, fused) and the live handshake ratio per evaluated day; `refs`: accuracy
    reference lines (label -> value: the baselines, the world's ceiling, the paper) drawn across the days."""
    if not any(d.evaluate for d in run.days):
        return None
    days = [d.day for d in run.days]
    fig, ax = plt.subplots(figsize=(8, 4))
    def fused(key: str) -> list[float | None]:
        return [(d.evaluate or {}).get("test", {}).get("fused", {}).get(key) for d in run.days]

    live = [(d.evaluate or {}).get("live", {}).get("handshake_ratio") for d in run.days]
    series = {
        "accuracy": (fused("accuracy"), "o-", "#1f77b4"),
        "TPR (handshake)": (fused("tpr"), "^-", "#2ca02c"),
        "FPR (handshake)": (fused("fpr"), "v-", "#d62728"),
        "handshake ratio (live)": (live, "s--", "#9467bd"),
    }
    for label, (ys, style, colour) in series.items():
        x, y = _points(days, ys)
        ax.plot(x, y, style, color=colour, label=label if x else f"{label}: n/a (no case)")
    for (label, value), style in zip((refs or {}).items(), (":", "-.", "--", (0, (1, 4))), strict=False):
        ax.axhline(value, linestyle=style, color="#7f7f7f", linewidth=1, label=f"accuracy of {label}")
    ax.set_ylim(-0.03, 1.03)
    ax.set_ylabel("share (0 to 1)")
    ax.set_title("Evaluation per day (greedy fused policy)")
    _day_axis(ax, len(days))
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return _save(fig, path)


def table1_figure(rows: list[Variant], path: Path) -> Path | None:
    """Table I as grouped bars: mean over seeds, sample std as error bars; the paper's as black marks."""
    data = []
    for v in rows:
        got = [m for m in (last_metrics(r) for r in v.members) if m is not None]
        if got:
            data.append((v, got))
    if not data:
        return None
    fig, ax = plt.subplots(figsize=(9, 4))
    width = 0.8 / len(data)
    paper_labelled = False
    for i, (v, got) in enumerate(data):
        xs = [k + (i - (len(data) - 1) / 2) * width for k in range(len(TABLE1_METRICS))]
        stats = [mean_std([g[m] for g in got]) for m in TABLE1_METRICS]
        ax.bar(xs, [s[0] or 0.0 for s in stats], width * 0.9, yerr=[s[1] or 0.0 for s in stats], capsize=3,
               label=f"{v.label} (n={len(got)})")
        paper = paper_values(v)
        px = [x for x, m in zip(xs, TABLE1_METRICS, strict=True) if paper.get(m) is not None]
        py = [paper[m] for m in TABLE1_METRICS if paper.get(m) is not None]
        if px:
            ax.scatter(px, py, marker="_", s=400, linewidths=2.5, color="black", zorder=3,
                       label=None if paper_labelled else "the paper")
            paper_labelled = True
    ax.set_xticks(range(len(TABLE1_METRICS)))
    ax.set_xticklabels([METRIC_NAMES[m] for m in TABLE1_METRICS])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("share (0 to 1)")
    ax.set_title("Table I: last evaluated day, mean ± std over seeds (black bar: the paper)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return _save(fig, path)


def penalty_figure(groups: dict[str, dict[float, list[float]]], path: Path) -> Path | None:
    """Fig. 5: test accuracy against the failure penalty (mean ± std over seeds), one line per variant."""
    if len({p for g in groups.values() for p in g}) < 2:
        return None
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, g in groups.items():
        pens = sorted(g)
        stats = [mean_std(g[p]) for p in pens]
        ax.errorbar(pens, [s[0] for s in stats], yerr=[s[1] or 0.0 for s in stats], fmt="o-", capsize=3,
                    label=label)
    all_pens = sorted({p for g in groups.values() for p in g})
    ax.set_xticks(all_pens)
    ax.set_xticklabels([f"{p:g}" for p in all_pens])
    ax.set_xlabel("failure penalty (reward of a failed handshake = -penalty)")
    ax.set_ylabel("test accuracy (0 to 1)")
    ax.set_ylim(0, 1.03)
    ax.set_title("Fig. 5: accuracy against the failure penalty")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)
