"""CONTRIBUTING.md's map of the code names every module, and the README's
notebook recipe runs on a real results file."""

from __future__ import annotations

from pathlib import Path

from harness.testing.fixtures import run_into

ROOT = Path(__file__).resolve().parent.parent


def modules() -> list[str]:
    found = []
    for top in ("harness", "plugins"):
        for path in sorted((ROOT / top).rglob("*.py")):
            relative = path.relative_to(ROOT)
            if "tests" in relative.parts or relative.name == "conftest.py":
                continue
            found.append(relative.as_posix())
    return found


def test_contributing_maps_every_module() -> None:
    text = (ROOT / "CONTRIBUTING.md").read_text()
    missing = [module for module in modules() if f"`{module}`" not in text]
    assert not missing, f"CONTRIBUTING.md's layout does not name: {', '.join(missing)}"
    assert len(modules()) > 50  # the walk found the tree


def test_read_results_shape_after_a_run(tmp_path: Path) -> None:
    import harness

    out = tmp_path / "harness.db"
    run_into(out, ("pp",), "--dataset", "builtin", "--agents", "2,4", "--instances", "3")
    runs = harness.read_results(out)
    assert runs.shape[0] == 6
    assert {"method", "solved", "makespan", "sum_of_costs", "information_units", "param.restarts"} <= set(runs.columns)
    assert [c for c in runs.columns if c.startswith("iu.")], "one column per IU kind"
    assert (runs.filter(like="iu.").sum(axis=1) == runs["information_units"]).all()
