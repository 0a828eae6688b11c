"""An animation of a stored solution: the map, agents moving towards their
goals, and the alerts of the run's ledger (who was told what, and when).

An alert is one ledger disclosure. It is shown for three steps around the
timestep it concerns (its ``at``, else the earliest timestep it mentions,
else the start): a red ring on the agent that received it, which is the agent that had
to replan, and red marks on the cells it was told about. SVG uses SMIL
(plays in any browser); GIF needs Pillow (the plot extra).
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO
from xml.sax.saxutils import escape

from ..errors import HarnessError
from ..ledger import InformationLedger
from ..model import Instance, position

STEP_S = 0.4  # seconds per timestep


@dataclass(frozen=True)
class Alert:
    recipient: int
    kind: str
    first: int  # first frame shown
    last: int
    cells: tuple[tuple[int, int], ...]
    units: int


def alerts(ledger: InformationLedger | None, horizon: int) -> list[Alert]:
    found = []
    for disclosure in ledger or []:
        times = [t for _, _, t in disclosure.cells() if t >= 0]
        at = disclosure.at if disclosure.at >= 0 else min(times) if times else 0
        cells = tuple(sorted({(r, c) for r, c, _ in disclosure.cells()}))
        found.append(
            Alert(
                disclosure.recipient,
                disclosure.kind,
                max(0, at - 1),
                min(horizon - 1, at + 1),
                cells,
                disclosure.information_units,
            )
        )
    return found


def colours(agents: int) -> list[str]:
    """Evenly spread hues: agent ``i`` and its goal share one."""
    out = []
    for i in range(agents):
        r, g, b = colorsys.hsv_to_rgb((i * 0.618034) % 1.0, 0.65, 0.9)
        out.append(f"#{int(r * 255):02x}{int(g * 255):02x}{int(b * 255):02x}")
    return out


def _cell_size(instance: Instance) -> int:
    return max(4, min(24, 720 // max(instance.grid.width, instance.grid.height)))


def svg(instance: Instance, paths: list[list[tuple[int, int]]], found: list[Alert], title: str) -> str:
    size = _cell_size(instance)
    grid = instance.grid
    horizon = max(len(p) for p in paths)
    duration = f"{horizon * STEP_S:.2f}s"
    width, height = grid.width * size, grid.height * size + 2 * size
    hue = colours(instance.agents)
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}">',
        f"<title>{escape(title)}</title>",
        f'<rect width="{width}" height="{height}" fill="white"/>',
    ]
    for r in range(grid.height):
        for c in range(grid.width):
            if not grid.free[r, c]:
                parts.append(f'<rect x="{c * size}" y="{r * size}" width="{size}" height="{size}" fill="#333"/>')
    for agent, (r, c) in enumerate(instance.goals):
        parts.append(
            f'<rect x="{c * size + size * 0.2:.1f}" y="{r * size + size * 0.2:.1f}" width="{size * 0.6:.1f}" '
            f'height="{size * 0.6:.1f}" fill="none" stroke="{hue[agent]}" stroke-width="{max(1, size // 8)}"/>'
        )

    def track(agent: int) -> str:
        xs = ";".join(f"{position(paths[agent], t)[1] * size + size / 2:.1f}" for t in range(horizon))
        ys = ";".join(f"{position(paths[agent], t)[0] * size + size / 2:.1f}" for t in range(horizon))
        return (
            f'<animate attributeName="cx" values="{xs}" dur="{duration}" repeatCount="indefinite"/>'
            f'<animate attributeName="cy" values="{ys}" dur="{duration}" repeatCount="indefinite"/>'
        )

    def shown(alert: Alert) -> str:
        values = ";".join("1" if alert.first <= t <= alert.last else "0" for t in range(horizon))
        return (
            f'<animate attributeName="opacity" values="{values}" calcMode="discrete" '
            f'dur="{duration}" repeatCount="indefinite"/>'
        )

    for agent in range(instance.agents):
        r, c = instance.starts[agent]
        parts.append(
            f'<circle class="agent" cx="{c * size + size / 2}" cy="{r * size + size / 2}" r="{size * 0.4:.1f}" '
            f'fill="{hue[agent]}">{track(agent)}</circle>'
        )
    for alert in found:
        r, c = instance.starts[alert.recipient]
        parts.append(
            f'<circle class="alert" cx="{c * size + size / 2}" cy="{r * size + size / 2}" r="{size * 0.55:.1f}" '
            f'fill="none" stroke="red" stroke-width="{max(1, size // 6)}" opacity="0">'
            f"{track(alert.recipient)}{shown(alert)}</circle>"
        )
        for r, c in alert.cells:
            parts.append(
                f'<rect class="alerted-cell" x="{c * size + size * 0.35:.1f}" y="{r * size + size * 0.35:.1f}" '
                f'width="{size * 0.3:.1f}" height="{size * 0.3:.1f}" fill="red" opacity="0">{shown(alert)}</rect>'
            )
    parts.append(
        f'<text x="4" y="{grid.height * size + size * 1.4:.1f}" font-family="sans-serif" '
        f'font-size="{max(10, size)}">{escape(title)}: {len(found)} alerts</text>'
    )
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def gif(
    instance: Instance, paths: list[list[tuple[int, int]]], found: list[Alert], title: str, out: Path | BinaryIO
) -> int:
    """Write a GIF, one frame per timestep, to a file or a binary stream; returns the frame count."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        raise HarnessError("GIF animations need Pillow: pip install 'mapf-harness[plot]' (or write .svg)") from None
    size = _cell_size(instance)
    grid = instance.grid
    horizon = max(len(p) for p in paths)
    hue = colours(instance.agents)
    base = Image.new("RGB", (grid.width * size, grid.height * size + 2 * size), "white")
    draw = ImageDraw.Draw(base)
    for r in range(grid.height):
        for c in range(grid.width):
            if not grid.free[r, c]:
                draw.rectangle([c * size, r * size, c * size + size - 1, r * size + size - 1], fill="#333333")
    for agent, (r, c) in enumerate(instance.goals):
        inset = size * 0.2
        draw.rectangle(
            [c * size + inset, r * size + inset, (c + 1) * size - inset, (r + 1) * size - inset],
            outline=hue[agent],
            width=max(1, size // 8),
        )
    frames = []
    for t in range(horizon):
        frame = base.copy()
        pen = ImageDraw.Draw(frame)
        live = [a for a in found if a.first <= t <= a.last]
        for alert in live:
            for r, c in alert.cells:
                pen.rectangle(
                    [c * size + size * 0.35, r * size + size * 0.35, c * size + size * 0.65, r * size + size * 0.65],
                    fill="red",
                )
        for agent, path in enumerate(paths):
            r, c = position(path, t)
            pen.ellipse(
                [
                    c * size + size * 0.1,
                    r * size + size * 0.1,
                    (c + 1) * size - size * 0.1,
                    (r + 1) * size - size * 0.1,
                ],
                fill=hue[agent],
            )
        for alert in live:
            r, c = position(paths[alert.recipient], t)
            pen.ellipse(
                [
                    c * size - size * 0.05,
                    r * size - size * 0.05,
                    (c + 1) * size + size * 0.05,
                    (r + 1) * size + size * 0.05,
                ],
                outline="red",
                width=max(1, size // 6),
            )
        told = ", ".join(f"{a.recipient} ({a.kind}, {a.units} IU)" for a in live[:3]) + (
            " ..." if len(live) > 3 else ""
        )
        pen.text((4, grid.height * size + 2), f"{title}  t={t}" + (f"  alerted: {told}" if live else ""), fill="black")
        frames.append(frame)
    frames[0].save(out, format="GIF", save_all=True, append_images=frames[1:], duration=int(STEP_S * 1000), loop=0)
    return len(frames)
