"""The command line through click's real runner: exact output and exit codes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from harness.results.formats import write_visualizer
from harness.testing.fixtures import harness, user_error

RUN_10_50 = ["run", "--solver", "pp", "--dataset", "movingai", "--map", "random-32-32-20", "--scen", "1",
             "--agents", "10:50:10"]  # fmt: skip


def test_run_prints_the_table_then_json_reuses_every_run(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = str(tmp_path / "r.db")
    first = harness(*RUN_10_50, "--out", out)
    assert first.exit_code == 0, first.output
    lines = first.stdout.splitlines()
    assert "pp on movingai (5 runs" in lines[0]
    body = [line for line in lines if line.startswith("│ random-32-32-20")]
    assert [line.split("│")[2].strip() for line in body] == ["10", "20", "30", "40", "50"]
    assert [line.split("│")[4].strip() for line in body] == ["100.0"] * 5
    assert first.stderr.count("Finished random-32-32-20 random-1") == 5
    again = harness(*RUN_10_50, "--out", out, "--json")
    assert again.exit_code == 0
    runs = [json.loads(line) for line in again.stdout.splitlines()]
    assert [r["agents"] for r in runs] == [10, 20, 30, 40, 50]
    assert all(r["reused"] and r["status"] == "solved" for r in runs)
    assert set(runs[0]) >= {"solver", "map", "scen", "seed", "agents", "status", "makespan", "sum_of_costs",
                            "information_units", "runtime_s"}  # fmt: skip
    assert again.stderr.count("Skipped") == 5 and "Running" not in again.stderr
    forced = harness(*RUN_10_50[:-2], "--agents", "10", "--out", out, "--json", "--force")
    assert json.loads(forced.stdout)["reused"] is False


def test_generated_instances_on_the_builtin_dataset(tmp_path: Path) -> None:
    result = harness("run", "--solver", "pp", "--dataset", "builtin", "--instances", "2", "--seed", "5",
                     "--agents", "3", "--out", str(tmp_path / "r.db"), "--json")  # fmt: skip
    runs = [json.loads(line) for line in result.stdout.splitlines()]
    assert [(r["map"], r["seed"], r["scen"], r["status"]) for r in runs] == [
        ("lab-6x6", 5, None, "solved"), ("lab-6x6", 6, None, "solved")]  # fmt: skip


@pytest.mark.parametrize(
    "args, line",
    [
        (["--solver", "nope"], "unknown solver 'nope' (available: cbs, dcc, dhc, eph, follower-lite, fov-astar, icmapf, pp, scrimp)"),
        (
            ["--solver", "pp", "--map", "nowhere"],
            "unknown map 'nowhere' in dataset movingai (available: den312d, "
            "empty-16-16, random-32-32-20, random-64-64-20, room-32-32-4, warehouse-10-20-10-2-1)",
        ),
        (["--solver", "pp", "--agents", "10:x"], "--agents '10:x': expected a list like 10,20,30 or 10:100:10"),
        (["--solver", "pp", "--param", "colour=red"], "solver pp: unknown parameter 'colour' (known: order, restarts)"),
        (["--solver", "pp", "--param", "restarts=many"], "--param restarts=many: expected an integer of at least 0"),
        (["--solver", "pp", "--dataset", "nope"], "unknown dataset 'nope' (available: builtin, lab, movingai)"),
        (
            ["--solver", "pp", "--map", "den312d", "--scen", "1"],
            "map den312d has no random scenario 1 (available: none: use --instances N --seed S)",
        ),
    ],
)
def test_run_user_errors_are_one_line_and_exit_2(movingai, tmp_path: Path, args: list[str], line: str) -> None:  # type: ignore[no-untyped-def]
    user_error(harness("run", *args, "--out", str(tmp_path / "r.db")), line)
    assert not (tmp_path / "r.db").exists()  # nothing is written before the input is known to be good


def test_a_map_without_scenarios_gets_a_generated_instance(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    result = harness("run", "--solver", "pp", "--map", "den312d", "--agents", "8", "--out", str(tmp_path / "r.db"),
                     "--json")  # fmt: skip
    assert result.stderr.splitlines()[0] == (
        "Map den312d has no scenario files: generating 1 instance (seed 0); use --instances N --seed S for more"
    )
    assert json.loads(result.stdout)["seed"] == 0


def test_asking_for_a_scenario_type_the_map_lacks_is_an_error(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    result = harness("run", "--solver", "pp", "--scen-type", "even", "--out", str(tmp_path / "r.db"))
    user_error(result, "map random-32-32-20 has no even scenarios (it has random ones: --scen-type random), "
               "or generate instances with --instances N --seed S")  # fmt: skip


def test_agents_beyond_the_scenario_rows(movingai, mirror: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    result = harness("run", "--solver", "pp", "--agents", "5000", "--out", str(tmp_path / "r.db"))
    scen = Path(movingai.root) / "mapf-scen-random" / "scen-random" / "random-32-32-20-random-1.scen"
    rows = len((mirror / "scen-random" / scen.name).read_text().splitlines()) - 1
    user_error(result, f"{scen}: has {rows} rows, cannot make an instance with 5000 agents")


def test_debug_variable_shows_the_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    from harness.errors import HarnessError

    monkeypatch.setenv("HARNESS_DEBUG", "1")
    with pytest.raises(HarnessError):
        harness("run", "--solver", "nope")


# --- validate -------------------------------------------------------------------

CORRIDOR_MAP = "type octile\nheight 2\nwidth 5\nmap\n.....\n@@.@@\n"
CORRIDOR_SCEN = (
    "version 1\n0\tc.map\t5\t2\t0\t0\t4\t0\t4\n0\tc.map\t5\t2\t4\t0\t0\t0\t4\n0\tc.map\t5\t2\t2\t1\t2\t0\t1\n"
)


@pytest.fixture
def corridor(tmp_path: Path) -> Path:
    (tmp_path / "c.map").write_text(CORRIDOR_MAP)
    (tmp_path / "c.scen").write_text(CORRIDOR_SCEN)
    return tmp_path


def check(folder: Path, agents: int, steps: list[str]):  # type: ignore[no-untyped-def]
    (folder / "s.txt").write_text(
        "agents=%d\nsolution=\n" % agents + "".join(f"{t}:{s}\n" for t, s in enumerate(steps))
    )
    return harness("validate", "--map", str(folder / "c.map"), "--scen", str(folder / "c.scen"),
                   "--agents", str(agents), "--solution", str(folder / "s.txt"))  # fmt: skip


def test_validate_accepts_a_valid_solution(corridor: Path) -> None:
    # Agent 2 waits in the side pocket (2,1) while agent 0 passes, then goes up to its goal (2,0).
    result = check(corridor, 1, ["(0,0),", "(1,0),", "(2,0),", "(3,0),", "(4,0),"])
    assert (result.exit_code, result.stdout) == (0, "valid: 1 agents, makespan 4, sum of costs 4\n")


def test_validate_rejects_a_vertex_conflict(corridor: Path) -> None:
    result = check(corridor, 2, ["(0,0),(4,0),", "(1,0),(3,0),", "(2,0),(2,0),", "(3,0),(1,0),", "(4,0),(0,0),"])
    assert result.exit_code == 1
    assert result.stdout.splitlines() == [
        "vertex_conflict: agent 0 and agent 1 occupy the same cell at t=2 (0,2)",
        "invalid: 1 violation(s)",
    ]


def test_validate_rejects_a_swap(corridor: Path) -> None:
    steps = ["(0,0),(4,0),", "(1,0),(3,0),", "(2,0),(3,0),", "(3,0),(2,0),", "(4,0),(1,0),", "(4,0),(0,0),"]
    result = check(corridor, 2, steps)
    assert result.exit_code == 1
    assert result.stdout.splitlines() == [
        "edge_conflict: agent 0 and agent 1 swap cells at t=3 (0,2) (0,3)",
        "invalid: 1 violation(s)",
    ]


def test_validate_rejects_a_teleport(corridor: Path) -> None:
    result = check(corridor, 1, ["(0,0),", "(2,0),", "(3,0),", "(4,0),"])
    assert result.exit_code == 1
    assert result.stdout.splitlines()[0] == "teleport: agent 0 moves further than one cell at t=1 (0,0) (0,2)"


def test_validate_rejects_leaving_the_goal_early(corridor: Path) -> None:
    # Agent 1 comes out of the side pocket and reaches its goal (2,0) at t=1; agent 0
    # then walks through that goal at t=2, as if agent 1 had left it (disappear-at-target).
    (corridor / "c.scen").write_text("version 1\n0\tc.map\t5\t2\t0\t0\t4\t0\t4\n0\tc.map\t5\t2\t2\t1\t2\t0\t1\n")
    steps = ["(0,0),(2,1),", "(1,0),(2,0),", "(2,0),(2,0),", "(3,0),(2,0),", "(4,0),(2,0),"]
    result = check(corridor, 2, steps)
    assert result.exit_code == 1
    assert result.stdout.splitlines()[0] == (
        "target_conflict: agent 0 and agent 1 collide at a goal where an agent has already arrived "
        "(stay-at-target) at t=2 (0,2)"
    )
    # Stepping aside into the pocket while agent 0 passes, then coming back, is valid.
    fixed = ["(0,0),(2,1),", "(1,0),(2,0),", "(2,0),(2,1),", "(3,0),(2,0),", "(4,0),(2,0),"]
    result = check(corridor, 2, fixed)
    assert (result.exit_code, result.stdout) == (0, "valid: 2 agents, makespan 4, sum of costs 7\n")


def test_validate_round_trips_a_written_solution(corridor: Path) -> None:
    from harness.instances import from_scen
    from harness.model import Provenance
    from harness.movingai import read_map, read_scen

    inst = from_scen(read_map(corridor / "c.map"), read_scen(corridor / "c.scen"), 1, Provenance("t", "c", 1))
    (corridor / "w.txt").write_text(write_visualizer(inst, [[(0, 0), (0, 1), (0, 2), (0, 3), (0, 4)]], "pp"))
    result = harness("validate", "--map", str(corridor / "c.map"), "--scen", str(corridor / "c.scen"),
                     "--agents", "1", "--solution", str(corridor / "w.txt"))  # fmt: skip
    assert result.exit_code == 0


@pytest.mark.parametrize(
    "map_text, line",
    [
        ("type octile\nheight 2\nwidth 5\nmap\n.....\n@@x@@\n", "c.map:6: unknown map character 'x' in column 2"),
        ("type octile\nheight 2\nwidth 5\nmap\n.....\n", "c.map: has 1 map rows, the header says height 2"),
    ],
)
def test_validate_malformed_map(corridor: Path, map_text: str, line: str) -> None:
    (corridor / "c.map").write_text(map_text)
    user_error(check(corridor, 1, ["(0,0),"]), f"{corridor}/{line}")


def test_validate_malformed_scen_and_solution(corridor: Path) -> None:
    (corridor / "c.scen").write_text("version 1\n0\tc.map\t5\t2\t0\t0\t4\t0\n")
    user_error(check(corridor, 1, ["(0,0),"]), f"{corridor}/c.scen:2: expected 9 tab-separated fields, found 8")
    (corridor / "c.scen").write_text(CORRIDOR_SCEN)
    (corridor / "s.txt").write_text("0:(0,0),\n1:(1,0)(2,0),\n")
    result = harness("validate", "--map", str(corridor / "c.map"), "--scen", str(corridor / "c.scen"),
                     "--agents", "1", "--solution", str(corridor / "s.txt"))  # fmt: skip
    user_error(result, f"{corridor}/s.txt:2: cannot read the cell list '(1,0)(2,0),'")


# --- datasets ---------------------------------------------------------------------


def test_datasets_list_and_info(movingai) -> None:  # type: ignore[no-untyped-def]
    listing = harness("datasets", "list")
    assert listing.exit_code == 0 and "builtin" in listing.stdout and "movingai" in listing.stdout
    info = json.loads(harness("datasets", "info", "movingai").stdout)
    assert info["fetched"] is True and "den312d" in info["maps"]


def test_datasets_fetch_refuses_a_path_escaping_archive(tmp_path: Path, data_dir: Path, mirror: Path) -> None:
    import zipfile

    source = tmp_path / "src"
    source.mkdir()
    shutil.copy(mirror / "mapf-map.zip", source)
    with zipfile.ZipFile(source / "mapf-scen-random.zip", "w") as bundle:
        bundle.writestr("../escape.scen", "version 1\n")
    result = harness("datasets", "fetch", "movingai", "--from", str(source))
    archive = (source / "mapf-scen-random.zip").as_uri()
    user_error(result, f"{archive}: member '../escape.scen' would escape the data directory; refusing")


def test_datasets_fetch_refuses_a_corrupted_archive(tmp_path: Path, data_dir: Path, mirror: Path) -> None:
    source = tmp_path / "src"
    source.mkdir()
    shutil.copy(mirror / "mapf-scen-random.zip", source)
    (source / "mapf-map.zip").write_bytes(b"PK\x03\x04 not really a zip")
    result = harness("datasets", "fetch", "movingai", "--from", str(source))
    archive = (source / "mapf-map.zip").as_uri()
    user_error(result, f"{archive}: corrupted archive (File is not a zip file)")


def test_datasets_fetch_from_a_missing_directory(tmp_path: Path) -> None:
    user_error(harness("datasets", "fetch", "movingai", "--from", str(tmp_path / "nope")),
               f"--from {tmp_path / 'nope'}: no such directory")  # fmt: skip


def test_the_readme_main_job_defaults(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    result = harness("run", "--solver", "pp", "--dataset", "movingai", "--out", str(tmp_path / "r.db"), "--json")
    runs = [json.loads(line) for line in result.stdout.splitlines()]
    assert [(r["map"], r["scen"], r["agents"], r["time_limit"]) for r in runs] == [
        ("random-32-32-20", 1, n, 60.0) for n in (10, 20, 30)]  # fmt: skip


def test_a_table_of_runs_none_of_which_solved_shows_dashes(tmp_path: Path) -> None:
    result = harness("run", "--solver", "pp", "--dataset", "builtin", "--agents", "2", "--time-limit", "0.000001",
                     "--out", str(tmp_path / "r.db"))  # fmt: skip
    assert result.exit_code == 0, result.output
    row = next(line for line in result.stdout.splitlines() if "lab-6x6" in line)
    assert [cell.strip() for cell in row.strip("│ ").split("│")][3:7] == ["0.0", "-", "-", "-"]
