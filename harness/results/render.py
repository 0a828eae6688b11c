"""A results table as text: rich (terminal), Markdown, CSV, LaTeX (booktabs) or JSON.

Every format shows the same numbers; the best value of each metric in a row is
bold where the format has bold (rich, Markdown, LaTeX) and flagged in JSON.
With ``--relative-to`` the chosen metrics (IU by default) of every other
method are shown as the paper shows them, as multiples of the base method's
value in the same row (``12.3×``; the base shows its own value; ``-`` where
either is missing or the base's is 0), and so are the paper's numbers beside
them; JSON gives the multiple as ``relative``.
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
    """A relative value with three significant figures (``0.00162×``, ``23.4×``, ``2400×``)."""
    return f"{value:.0f}×" if abs(value) >= 1000 else f"{value:#.3g}".rstrip(".") + "×"


def relative(table: Table, row: tuple[str, ...], method: str, metric: str) -> float | None:
    """``method``'s measured ``metric`` over the base method's in ``row``
    (None where either is missing or the base's is 0)."""
    measured = table.value(row, method, metric)
    assert table.relative_to is not None
    reference = table.value(row, table.relative_to, metric)
    if measured is None or measured.mean is None or reference is None or not reference.mean:
        return None
    return measured.mean / reference.mean


def _published_ratio(table: Table, row: tuple[str, ...], method: str, metric: str) -> float | None:
    """The paper's value of ``metric`` for ``method`` over its value for the base, in ``row``."""
    assert table.relative_to is not None
    published = table.paper.get((row, method), {}).get(metric)
    reference = table.paper.get((row, table.relative_to), {}).get(metric)
    return None if published is None or not reference else published / reference


def cell_text(table: Table, row: tuple[str, ...], method: str, metric: str, part: str, pm: str = "±") -> str:
    if table.is_relative(method, metric):
        return _relative_text(table, row, method, metric, part, pm)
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
    text = _number(table, measured.mean, metric)
    if table.spread and measured.spread is not None:
        text += f" {pm} {measured.spread:.{table.metric(metric).digits}f}"
    return text


def _relative_text(table: Table, row: tuple[str, ...], method: str, metric: str, part: str, pm: str) -> str:
    """A relative cell: the measured multiple (its spread in units of the
    base's mean, like the value), the paper's multiple, or the two's difference."""
    measured = relative(table, row, method, metric)
    published = _published_ratio(table, row, method, metric)
    if part == "paper":
        return "-" if published is None else ratio(published)
    if part == "diff":
        if measured is None or published is None:
            return "-"
        return ("+" if measured >= published else "") + ratio(measured - published)
    if measured is None:
        return "-"
    own, base = table.value(row, method, metric), table.value(row, str(table.relative_to), metric)
    if table.spread and own is not None and own.spread is not None and base is not None and base.mean:
        return f"{ratio(measured)} {pm} {ratio(own.spread / base.mean)}"
    return ratio(measured)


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
            text = text.replace("PLUSMINUS", r"$\pm$").replace("×", r"$\times$")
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
                if table.is_relative(method, metric):
                    values[metric]["relative"] = relative(table, row, method, metric)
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
        "relative": list(table.relative),
    }
    return json.dumps({**meta, "rows": rows}, indent=2) + "\n"
