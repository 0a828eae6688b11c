"""The paper's figures from stored runs, headless (matplotlib's Agg backend).

``results``: per map (rows) SR, MS, IU (log scale) and runtime (columns)
against agent count, one line per method with a band of one standard
deviation (SR: a 95 % normal-approximation interval of the proportion);
MS and IU over solved runs, as in the tables. ``strategy usage``: per map,
the conflicts each repair tier resolved, per agent count, for every method
that reports ``resolved_by_tier`` (IC-MAPF). Each method keeps its colour in
every figure.
"""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path
from statistics import mean, stdev
from typing import Any

from .errors import HarnessError
from .tables import metric_values, method_names

PANELS = (("SR", "success rate (%)"), ("MS", "makespan (timesteps)"), ("IU", "information units (log)"),
          ("runtime", "runtime (s)"))  # fmt: skip
TIER_ORDER = ("yield", "static", "dynamic", "joint")


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise HarnessError("plots need the plot extra: pip install 'mapf-harness[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["svg.fonttype"] = "none"  # SVG text stays text: searchable and editable
    return plt


def _series(members: list[sqlite3.Row], metric: str) -> tuple[float, float] | None:
    if metric == "SR":
        p = sum(r["status"] == "solved" for r in members) / len(members)
        return 100 * p, 100 * 1.96 * math.sqrt(p * (1 - p) / len(members))
    values = metric_values(members, metric)
    if not values:
        return None
    return mean(values), stdev(values) if len(values) > 1 else 0.0


def plot_all(runs: list[sqlite3.Row], out: Path) -> list[Path]:
    """Write every figure as PNG and SVG into ``out``; the paths written."""
    if not runs:
        raise HarnessError("the results file holds no runs yet")
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    method = method_names(runs)
    methods = sorted(set(method.values()))
    palette = plt.get_cmap("tab10")
    colour = {m: palette(i % 10) for i, m in enumerate(methods)}
    style = {m: ("-", "--", ":", "-.")[i % 4] for i, m in enumerate(methods)}  # overlapping lines stay visible
    maps = sorted({r["map"] for r in runs})
    written = []
    figure, axes = plt.subplots(len(maps), len(PANELS), figsize=(4.2 * len(PANELS), 3.2 * len(maps)), squeeze=False)
    for row, map_name in enumerate(maps):
        for col, (metric, label) in enumerate(PANELS):
            ax = axes[row][col]
            for name in methods:
                members: dict[int, list[sqlite3.Row]] = {}
                for r in runs:
                    if r["map"] == map_name and method[id(r)] == name:
                        members.setdefault(r["agents"], []).append(r)
                points = [(n, _series(rs, metric)) for n, rs in sorted(members.items())]
                points = [(n, s) for n, s in points if s is not None and (metric != "IU" or s[0] > 0)]
                if not points:
                    continue
                xs = [n for n, _ in points]
                ys = [s[0] for _, s in points]
                low = [max(s[0] - s[1], 0 if metric == "SR" else s[0] * 0.1 if metric == "IU" else 0) for _, s in points]
                high = [min(s[0] + s[1], 100) if metric == "SR" else s[0] + s[1] for _, s in points]
                ax.plot(xs, ys, marker="o", markersize=3, color=colour[name], linestyle=style[name], label=name)
                ax.fill_between(xs, low, high, color=colour[name], alpha=0.15, linewidth=0)
            if metric == "IU":
                ax.set_yscale("log")
            if metric == "SR":
                ax.set_ylim(-5, 105)
            ax.set_xlabel("agents")
            ax.set_ylabel(label)
            ax.set_title(f"{map_name}: {metric}", fontsize=9)
            ax.grid(alpha=0.3)
    handles = [plt.Line2D([], [], color=colour[m], linestyle=style[m], marker="o", label=m) for m in methods]
    figure.legend(handles=handles, loc="upper center", ncol=len(methods), frameon=False)
    figure.tight_layout(rect=(0, 0, 1, 1 - 0.35 / (3.2 * len(maps))))
    written += _save(figure, out / "results", plt)
    usage = [r for r in runs if r["stats"] and "resolved_by_tier" in json.loads(r["stats"])]
    if usage:
        written += _strategy_usage(usage, method, colour, out, plt)
    return written


def _strategy_usage(runs: list[sqlite3.Row], method: dict[int, str], colour: dict[str, Any], out: Path,
                    plt: Any) -> list[Path]:  # fmt: skip
    """Mean conflicts resolved per instance by each tier, stacked, per agent count and map."""
    maps = sorted({r["map"] for r in runs})
    solvers = sorted({method[id(r)] for r in runs})
    figure, axes = plt.subplots(len(solvers), len(maps), figsize=(4.2 * len(maps), 3.4 * len(solvers)), squeeze=False)
    tiers = list(TIER_ORDER) + sorted({t for r in runs for t in json.loads(r["stats"])["resolved_by_tier"]} - set(TIER_ORDER))
    shades = plt.get_cmap("viridis")
    for i, solver in enumerate(solvers):
        for j, map_name in enumerate(maps):
            ax = axes[i][j]
            members: dict[int, list[dict[str, Any]]] = {}
            for r in runs:
                if r["map"] == map_name and method[id(r)] == solver:
                    members.setdefault(r["agents"], []).append(json.loads(r["stats"]))
            counts = sorted(members)
            bottom = [0.0] * len(counts)
            for k, tier in enumerate(tiers):
                heights = [mean(s["resolved_by_tier"].get(tier, 0) for s in members[n]) for n in counts]
                ax.bar([str(n) for n in counts], heights, bottom=bottom, label=tier,
                       color=shades(k / max(1, len(tiers) - 1)))  # fmt: skip
                bottom = [b + h for b, h in zip(bottom, heights)]
            deferred = [mean(s.get("deferred", 0) for s in members[n]) for n in counts]
            if any(deferred):
                ax.plot([str(n) for n in counts], deferred, color="black", marker="x", linestyle="none",
                        label="deferred agents")  # fmt: skip
            ax.set_xlabel("agents")
            ax.set_ylabel("conflicts resolved per instance")
            ax.set_title(f"{solver} on {map_name}", fontsize=9, color=colour[solver])
            ax.grid(alpha=0.3, axis="y")
    axes[0][0].legend(fontsize=7)
    figure.tight_layout()
    return _save(figure, out / "strategy-usage", plt)


def _save(figure: Any, stem: Path, plt: Any) -> list[Path]:
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    figure.savefig(paths[0], dpi=130)
    figure.savefig(paths[1])
    plt.close(figure)
    return paths
