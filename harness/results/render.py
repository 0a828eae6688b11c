"""A results table as text: rich (terminal), Markdown, CSV, LaTeX (booktabs) or JSON.

Every format shows the same numbers; the best value of each metric in a row is
bold where the format has bold (rich, Markdown, LaTeX) and flagged in JSON.
"""

from __future__ import annotations

import csv
import io
import json
from typing import Any

from rich.table import Table as RichTable

from ..interfaces import Better
from .tables import PAPER_METRICS, Table

LATEX_ARROW = {Better.HIGHER: r"$\uparrow$", Better.LOWER: r"$\downarrow$"}


def columns(table: Table) -> list[tuple[str, str, str]]:
    """``(method, metric, part)``; part is ``value``, ``paper`` or ``diff``."""
    out = []
    for method in table.methods:
        for metric in table.labels:
            out.append((method, metric, "value"))
            if table.paper and metric in PAPER_METRICS:
                out.extend([(method, metric, "paper"), (method, metric, "diff")])
    return out


def _number(table: Table, value: float | None, metric: str) -> str:
    return "-" if value is None else f"{value:.{table.metric(metric).digits}f}"


def ratio(value: float) -> str:
    """A relative value with three significant figures (``0.00162x``, ``23.4x``, ``2400x``)."""
    return f"{value:.0f}x" if abs(value) >= 1000 else f"{value:#.3g}".rstrip(".") + "x"


def cell_text(table: Table, row: tuple[str, ...], method: str, metric: str, part: str, pm: str = "±") -> str:
    measured = table.value(row, method, metric)
    published = table.paper.get((row, method), {}).get(metric)
    if part == "paper":
        return _number(table, published, metric)
    if part == "diff":
        if measured is None or measured.mean is None or published is None:
            return "-"
        return f"{measured.mean - published:+.{table.metric(metric).digits}f}"
    if measured is None or measured.mean is None:
        return "-"
    if metric == "IU" and table.relative_to and method != table.relative_to:
        reference = table.value(row, table.relative_to, "IU")
        if reference is None or not reference.mean:
            return "-"
        text = ratio(measured.mean / reference.mean)
        if table.spread and measured.spread is not None:
            text += f" {pm} {ratio(measured.spread / reference.mean)}"  # in units of the reference, like the value
        return text
    text = _number(table, measured.mean, metric)
    if table.spread and measured.spread is not None:
        text += f" {pm} {measured.spread:.{table.metric(metric).digits}f}"
    return text


def _heading(table: Table, method: str, metric: str, part: str, arrows: bool = True) -> str:
    arrow = table.metric(metric).arrow if arrows else ""
    name = {"value": metric + arrow, "paper": f"{metric} paper", "diff": f"{metric} Δ"}[part]
    return f"{method} {name}"


def _labels(table: Table) -> list[str]:
    return list(table.by)


def _marked(table: Table, row: tuple[str, ...], mark: str, close: str, pm: str = "±") -> list[str]:
    """The row's cells, each best value wrapped in ``mark ... close``."""
    cells = []
    for method, metric, part in columns(table):
        text = cell_text(table, row, method, metric, part, pm)
        bold = part == "value" and method in table.best(row, metric) and text != "-"
        cells.append(f"{mark}{text}{close}" if bold else text)
    return cells


def to_rich(table: Table, title: str) -> RichTable:
    out = RichTable(title=title)
    for label in _labels(table):
        out.add_column(label, no_wrap=True)
    for method, metric, part in columns(table):
        out.add_column(_heading(table, method, metric, part), justify="right")
    for row in table.rows:
        out.add_row(*row, *_marked(table, row, "[bold]", "[/bold]"))
    return out


def to_markdown(table: Table) -> str:
    head = [*_labels(table), *(_heading(table, m, k, p) for m, k, p in columns(table))]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in table.rows:
        lines.append("| " + " | ".join([*row, *_marked(table, row, "**", "**")]) + " |")
    return "\n".join(lines) + "\n"


def to_csv(table: Table) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*_labels(table), *(_heading(table, m, k, p, arrows=False) for m, k, p in columns(table))])
    for row in table.rows:
        writer.writerow([*row, *(cell_text(table, row, m, k, p, pm="+-") for m, k, p in columns(table))])
    return buffer.getvalue()


LATEX_SPECIAL = {
    **{"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#", "$": r"\$"},
    **{"{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"},
}


def _latex_escape(text: str) -> str:
    return "".join(LATEX_SPECIAL.get(char, char) for char in text)


def to_latex(table: Table, caption: str = "") -> str:
    """A booktabs table: one column group per method, ``\\cmidrule`` under each."""
    cols = columns(table)
    per_method = len(cols) // max(1, len(table.methods))
    keys = len(table.by)
    lines = [r"\begin{table}[t]", r"\centering", r"\begin{tabular}{" + "l" * keys + "r" * len(cols) + "}", r"\toprule"]
    groups = [rf"\multicolumn{{{per_method}}}{{c}}{{{_latex_escape(m)}}}" for m in table.methods]
    lines.append(" & " * keys + " & ".join(groups) + r" \\")
    rules = []
    for i in range(len(table.methods)):
        first = keys + 1 + i * per_method
        rules.append(rf"\cmidrule(lr){{{first}-{first + per_method - 1}}}")
    lines.append(" ".join(rules))
    names = {
        "value": lambda k: _latex_escape(k) + LATEX_ARROW[table.metric(k).better],
        "paper": lambda k: f"{_latex_escape(k)} (paper)",
        "diff": lambda k: rf"{_latex_escape(k)} $\Delta$",
    }
    heads = [_latex_escape(label) for label in _labels(table)] + [names[p](k) for _, k, p in cols]
    lines.append(" & ".join(heads) + r" \\")
    lines.append(r"\midrule")
    for row in table.rows:
        cells = []
        for method, metric, part in cols:
            text = _latex_escape(cell_text(table, row, method, metric, part, pm="PLUSMINUS"))
            text = text.replace("PLUSMINUS", r"$\pm$")
            if metric == "IU" and part == "value":
                text = text.replace("x", r"$\times$")
            if part == "value" and method in table.best(row, metric) and text != "-":
                text = rf"\textbf{{{text}}}"
            cells.append(text)
        lines.append(" & ".join([*(_latex_escape(v) for v in row), *cells]) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if caption:
        lines.append(rf"\caption{{{_latex_escape(caption)}}}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


def to_json(table: Table) -> str:
    rows: list[dict[str, Any]] = []
    for row in table.rows:
        entry: dict[str, Any] = dict(zip(table.by, row))
        methods: dict[str, Any] = {}
        for method in table.methods:
            values: dict[str, Any] = {}
            for metric in table.labels:
                measured = table.value(row, method, metric)
                values[metric] = {
                    "mean": measured.mean if measured else None,
                    "spread": measured.spread if measured else None,
                    "n": measured.n if measured else 0,
                    "best": method in table.best(row, metric),
                }
                if table.paper and metric in PAPER_METRICS:
                    values[metric]["paper"] = table.paper.get((row, method), {}).get(metric)
            methods[method] = values
        entry["methods"] = methods
        rows.append(entry)
    meta = {
        "by": list(table.by),
        "metrics": list(table.labels),
        "methods": table.methods,
        "higher_is_better": sorted(m.label for m in table.metrics if m.better is Better.HIGHER),
        "spread": table.spread,
        "relative_to": table.relative_to,
    }
    return json.dumps({**meta, "rows": rows}, indent=2) + "\n"
