"""Plots and animations: written, viewable, labelled, and showing the stored run."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest
from PIL import Image

from harness.model import position
from harness.results.store import ResultStore, unpack_ledger, unpack_paths
from harness.testing.fixtures import harness, run_into, user_error

SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def results(movingai, tmp_path_factory) -> Path:  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("figures") / "r.db"
    run_into(out, ("icmapf", "pp"), "--map", "random-32-32-20", "--scen", "1:2", "--agents", "10,30")
    return out


def test_plots_are_viewable_images_with_labelled_axes(results: Path, tmp_path: Path) -> None:
    done = harness("plot", str(results), "--out", str(tmp_path))
    assert done.exit_code == 0, done.output
    for name in ("results", "strategy-usage"):
        with Image.open(tmp_path / f"{name}.png") as image:
            image.verify()
        with Image.open(tmp_path / f"{name}.png") as image:
            assert image.size[0] > 400 and image.size[1] > 200
            assert len(image.convert("L").getcolors(maxcolors=65536) or []) > 10  # not a blank canvas
        text = "".join(ElementTree.parse(tmp_path / f"{name}.svg").getroot().itertext())
        assert "agents" in text
    text = "".join(ElementTree.parse(tmp_path / "results.svg").getroot().itertext())
    for label in ("success rate (%)", "makespan (timesteps)", "information units (log)", "runtime (s)", "icmapf", "pp"):
        assert label in text
    assert "conflicts resolved per instance" in "".join(
        ElementTree.parse(tmp_path / "strategy-usage.svg").getroot().itertext()
    )


def _icmapf_run(results: Path):  # type: ignore[no-untyped-def]
    with ResultStore(results) as store:
        return max((r for r in store.runs() if r["solver"] == "icmapf"), key=lambda r: r["information_units"])


def test_svg_animation_moves_every_agent_along_its_path_and_rings_the_alerted(results: Path, tmp_path: Path) -> None:
    row = _icmapf_run(results)
    paths, ledger = unpack_paths(row["solution"]), unpack_ledger(row["ledger"])
    assert ledger is not None and len(ledger) > 0 and all(d.at >= 0 for d in ledger)  # alert times survive the store
    out = tmp_path / "a.svg"
    assert harness("show", str(results), "--run", str(row["id"]), "--out", str(out)).exit_code == 0
    root = ElementTree.parse(out).getroot()
    agents = [c for c in root.iter(f"{SVG}circle") if c.get("class") == "agent"]
    rings = [c for c in root.iter(f"{SVG}circle") if c.get("class") == "alert"]
    assert len(agents) == len(paths) and len(rings) == len(ledger)
    horizon = max(len(p) for p in paths)
    size = float(agents[0].get("r")) / 0.4
    for agent, circle in enumerate(agents):
        xs = next(a for a in circle if a.get("attributeName") == "cx").get("values").split(";")
        ys = next(a for a in circle if a.get("attributeName") == "cy").get("values").split(";")
        assert len(xs) == len(ys) == horizon
        for t in range(horizon):
            r, c = position(paths[agent], t)
            assert (float(ys[t]), float(xs[t])) == (r * size + size / 2, c * size + size / 2)
    for ring, disclosure in zip(rings, ledger):
        shown = next(a for a in ring if a.get("attributeName") == "opacity").get("values").split(";")
        assert shown[min(disclosure.at, horizon - 1)] == "1"  # visible at the conflict it was sent for


def test_gif_has_a_frame_per_timestep(results: Path, tmp_path: Path) -> None:
    row = _icmapf_run(results)
    paths = unpack_paths(row["solution"])
    out = tmp_path / "a.gif"
    assert harness("show", str(results), "--run", str(row["id"]), "--out", str(out)).exit_code == 0
    with Image.open(out) as image:
        assert image.n_frames == max(len(p) for p in paths)
    user_error(harness("show", str(results), "--run", str(row["id"]), "--out", str(tmp_path / "a.mp4")),
               f"--out {tmp_path / 'a.mp4'}: the animation is written as .gif or .svg")  # fmt: skip


def test_missing_extras_are_one_line(results: Path, tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if the plot extra were not installed
    monkeypatch.setitem(sys.modules, "PIL", None)
    user_error(
        harness("plot", str(results), "--out", str(tmp_path)),
        "plots need the plot extra: pip install 'mapf-harness[plot]'",
    )
    user_error(harness("show", str(results), "--run", "1", "--out", str(tmp_path / "a.gif")),
               "GIF animations need Pillow: pip install 'mapf-harness[plot]' (or write .svg)")  # fmt: skip
    monkeypatch.setitem(sys.modules, "distributed", None)
    from harness.sweep import DaskBackend

    with pytest.raises(Exception, match=r"--dask needs the dask extra"):
        DaskBackend("local", 1)
