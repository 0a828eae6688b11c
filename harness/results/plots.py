"""The paper's figures from the results frame, headless (matplotlib's Agg backend).

``results``: per map (rows) one panel per metric (SR, MS, IU and runtime by
default; any metric a plugin declares) against agent count, one line per
method with a band of one standard deviation (SR: a 95 % normal-approximation
interval of the proportion); means over solved or all runs as in the tables.
Every solver statistic declared as a breakdown with a ``figure`` name
(IC-MAPF's conflicts resolved per repair tier: ``strategy-usage``) gets a
stacked-bar figure of that name, its keys in their declared order. Each method
keeps its colour in every figure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import pandas as pd

from ..errors import HarnessError
from ..interfaces import Statistic
from .declarations import DEFAULT_PANELS, SR, Metric, breakdowns, metric, solver_statistics
from .tables import aggregate


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise HarnessError("plots need the plot extra: pip install 'mapf-harness[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["svg.fonttype"] = "none"  # SVG text stays text: searchable and editable
    return plt


def plot_all(frame: pd.DataFrame, out: Path, panels: tuple[str, ...] = DEFAULT_PANELS) -> list[Path]:
    """Write every figure as PNG and SVG into ``out``; the paths written."""
    if frame.empty:
        raise HarnessError("the results file holds no runs yet")
    chosen = tuple(metric(label) for label in panels)
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    methods = sorted(set(frame["method"]))
    palette = plt.get_cmap("tab10")
    colour = {m: palette(i % 10) for i, m in enumerate(methods)}
    style = {m: ("-", "--", ":", "-.")[i % 4] for i, m in enumerate(methods)}  # overlapping lines stay visible
    written = _results_figure(frame, chosen, methods, colour, style, out, plt)
    solvers = sorted(set(frame["solver"]))
    for statistic in breakdowns(solvers):
        columns = [c for c in frame.columns if c.startswith(f"stat.{statistic.name}.")]
        users = frame[frame[columns].notna().any(axis=1)] if columns else frame.iloc[0:0]
        if not users.empty:
            marks = [s for s in solver_statistics(solvers) if s.figure == statistic.figure and not s.breakdown]
            written += _breakdown_figure(users, statistic, marks, colour, out, plt)
    return written


def _results_figure(
    frame: pd.DataFrame,
    chosen: tuple[Metric, ...],
    methods: list[str],
    colour: dict[str, Any],
    style: dict[str, str],
    out: Path,
    plt: Any,
) -> list[Path]:
    maps = sorted(set(frame["map"]))
    series = _per_map_and_method(aggregate(frame, ["map", "method", "agents"], chosen, "std"))
    size = (4.2 * len(chosen), 3.2 * len(maps))
    figure, axes = plt.subplots(len(maps), len(chosen), figsize=size, squeeze=False)
    for row, map_name in enumerate(maps):
        for col, m in enumerate(chosen):
            ax = axes[row][col]
            for name in methods:
                if (map_name, name) in series:
                    _draw_series(ax, series[(map_name, name)], m, name, colour[name], style[name])
            _label_panel(ax, map_name, m)
    handles = [plt.Line2D([], [], color=colour[m], linestyle=style[m], marker="o", label=m) for m in methods]
    figure.legend(handles=handles, loc="upper center", ncol=len(methods), frameon=False)
    figure.tight_layout(rect=(0, 0, 1, 1 - 0.35 / (3.2 * len(maps))))
    return _save(figure, out / "results", plt)


def _per_map_and_method(stats: pd.DataFrame) -> dict[tuple[str, str], pd.DataFrame]:
    """Aggregates indexed by (first, second, agents) as one frame per (first, second), indexed by agents."""
    return {
        cast(tuple[str, str], key): part.droplevel([0, 1]).sort_index() for key, part in stats.groupby(level=[0, 1])
    }


def _draw_series(ax: Any, part: pd.DataFrame, m: Metric, name: str, colour: Any, style: str) -> None:
    """One method's line and band on one panel (``part``: its aggregates by agent count)."""
    mean, spread = part[(m.label, "mean")], part[(m.label, "spread")].fillna(0.0)
    if m is SR:  # a 95 % interval of the proportion, over all runs
        p = mean / 100.0
        spread = 100 * 1.96 * (p * (1 - p) / part[(m.label, "n")]).pow(0.5)
    keep = mean.notna() & ((mean > 0) if m.log else True)
    xs, ys, spread = list(part.index[keep]), mean[keep], spread[keep]
    if not xs:
        return
    low = (ys - spread).clip(lower=ys * 0.1 if m.log else 0)  # a log axis has no 0: a tenth of the mean
    high = (ys + spread).clip(upper=100) if m is SR else ys + spread
    ax.plot(xs, list(ys), marker="o", markersize=3, color=colour, linestyle=style, label=name)
    ax.fill_between(xs, list(low), list(high), color=colour, alpha=0.15, linewidth=0)


def _label_panel(ax: Any, map_name: str, m: Metric) -> None:
    if m.log:
        ax.set_yscale("log")
    if m is SR:
        ax.set_ylim(-5, 105)
    ax.set_xlabel("agents")
    ax.set_ylabel(m.title + (" (log)" if m.log else ""))
    ax.set_title(f"{map_name}: {m.label}", fontsize=9)
    ax.grid(alpha=0.3)


def _breakdown_figure(
    frame: pd.DataFrame, statistic: Statistic, marks: list[Statistic], colour: dict[str, Any], out: Path, plt: Any
) -> list[Path]:
    """Mean count per instance of each key of ``statistic``, stacked, per agent
    count and map; each statistic of ``marks`` (declared for the same figure)
    drawn over the bars as markers of its mean, where it is not 0 (labelled by its ``axis``)."""
    prefix = f"stat.{statistic.name}."
    present = sorted(c[len(prefix) :] for c in frame.columns if c.startswith(prefix))
    keys = [*statistic.order, *(k for k in present if k not in statistic.order)]
    columns = {f"{prefix}{k}": frame[f"{prefix}{k}"] if f"{prefix}{k}" in frame else 0 for k in keys}
    columns.update({f"stat.{s.name}": frame.get(f"stat.{s.name}", 0) for s in marks})
    filled = pd.DataFrame(columns, index=frame.index).apply(pd.to_numeric, errors="coerce").fillna(0)
    means = _per_map_and_method(filled.groupby([frame["method"], frame["map"], frame["agents"]]).mean())
    maps = sorted(set(frame["map"]))
    solvers = sorted(set(frame["method"]))
    size = (4.2 * len(maps), 3.4 * len(solvers))
    figure, axes = plt.subplots(len(solvers), len(maps), figsize=size, squeeze=False)
    shades = plt.get_cmap("viridis")
    for i, solver in enumerate(solvers):
        for j, map_name in enumerate(maps):
            ax = axes[i][j]
            if (solver, map_name) in means:
                part = means[(solver, map_name)]
                labels = [str(n) for n in part.index]
                bottom = [0.0] * len(labels)
                for k, key in enumerate(keys):
                    heights = list(part[f"{prefix}{key}"])
                    ax.bar(labels, heights, bottom=bottom, label=key, color=shades(k / max(1, len(keys) - 1)))
                    bottom = [b + h for b, h in zip(bottom, heights)]
                for mark, statistic_mark in zip("x+^v", marks):
                    values = list(part[f"stat.{statistic_mark.name}"])
                    if any(values):
                        label = statistic_mark.axis or statistic_mark.help
                        ax.plot(labels, values, color="black", marker=mark, linestyle="none", label=label)
            ax.set_xlabel("agents")
            ax.set_ylabel(statistic.help)
            ax.set_title(f"{solver} on {map_name}", fontsize=9, color=colour[solver])
            ax.grid(alpha=0.3, axis="y")
    axes[0][0].legend(fontsize=7)
    figure.tight_layout()
    assert statistic.figure is not None
    return _save(figure, out / statistic.figure, plt)


def _save(figure: Any, stem: Path, plt: Any) -> list[Path]:
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    figure.savefig(paths[0], dpi=130)
    figure.savefig(paths[1])
    plt.close(figure)
    return paths
