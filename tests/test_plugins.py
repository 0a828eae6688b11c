"""The plugin system: every hook, the registries' refusals, loading rules."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import click
import misbehaving
import pytest
from click.testing import CliRunner

from harness import Dataset, Meter, Statistic, hookimpl, hookspecs, plugins
from harness.cli import build
from harness.errors import HarnessError
from harness.results.store import ResultStore

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def registered():  # type: ignore[no-untyped-def]
    names: list[str] = []

    def add(plugin: object, name: str) -> None:
        plugins.register_plugin(plugin, name)
        names.append(name)

    yield add
    for name in names:
        plugins.unregister_plugin(name)


def test_register_solvers(registered, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    registered(misbehaving, "misbehaving")
    assert plugins.SOLVERS.get("chaos") is misbehaving.Chaos
    result = CliRunner().invoke(build(), ["run", "--solver", "chaos", "--dataset", "builtin", "--agents", "5",
                                          "--out", str(tmp_path / "r.db"), "--json"])  # fmt: skip
    assert json.loads(result.stdout)["status"] == "solved"


def test_a_harness_error_inside_solve_is_the_users_not_a_stored_run(registered, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    registered(misbehaving, "misbehaving")
    out = tmp_path / "r.db"
    args = ["run", "--solver", "chaos", "--dataset", "builtin", "--agents", "5,7", "--out", str(out)]
    result = CliRunner().invoke(build(), args)
    assert result.exit_code == 2
    assert result.stderr.splitlines()[-1] == "Error: solver chaos: --param nap=0.0: not enough sleep for seven agents"
    with ResultStore(out) as store:
        assert [r["agents"] for r in store.runs()] == [5]  # the 5-agent run is kept, the refused one not stored


class CountingMeter(Meter):
    name = "moves"

    def measure(self, instance, paths, ledger):  # type: ignore[no-untyped-def]
        return {"moves": None if paths is None else sum(a != b for p in paths for a, b in zip(p, p[1:]))}


def test_register_meters(registered, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    registered(SimpleNamespace(register_meters=hookimpl(lambda register: register(CountingMeter))), "moves")
    assert set(plugins.METERS.all()) == {"ledger", "moves", "fov", "messages", "global"}
    result = CliRunner().invoke(build(), ["run", "--solver", "pp", "--dataset", "builtin", "--map", "corridor-9x3",
                                          "--agents", "2", "--out", str(tmp_path / "r.db")])  # fmt: skip
    assert result.exit_code == 0
    with ResultStore(tmp_path / "r.db") as store:
        (row,) = store.runs()
    from harness.results.store import unpack_paths

    paths = unpack_paths(row["solution"])
    assert json.loads(row["metrics"])["moves"] == sum(a != b for p in paths for a, b in zip(p, p[1:]))


def test_register_executors() -> None:
    executor = plugins.EXECUTORS.get("dry-run")
    assert executor.name == "dry-run"
    with pytest.raises(HarnessError, match=r"unknown executor 'robots' \(available: dry-run, turtlebot4\)"):
        plugins.EXECUTORS.get("robots")


class TinyDataset(Dataset):
    name = "tiny"
    default_map = "strip"
    default_agents = "2"

    def maps(self):  # type: ignore[no-untyped-def]
        return ["strip"]

    def load_map(self, name):  # type: ignore[no-untyped-def]
        from harness.testing import grid

        if name != "strip":
            raise HarnessError(f"unknown map {name!r}")
        return grid("....", "....", "....", name="strip")

    def scenarios(self, map_name, scen_type):  # type: ignore[no-untyped-def]
        return []

    def scenario(self, map_name, scen_type, number, agents):  # type: ignore[no-untyped-def]
        raise HarnessError("no scenarios")


def test_register_datasets(registered, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    registered(SimpleNamespace(register_datasets=hookimpl(lambda register: register(TinyDataset))), "tiny")
    result = CliRunner().invoke(build(), ["run", "--solver", "pp", "--dataset", "tiny", "--instances", "3",
                                          "--out", str(tmp_path / "r.db"), "--json"])  # fmt: skip
    runs = [json.loads(line) for line in result.stdout.splitlines()]
    assert [(r["map"], r["seed"], r["status"]) for r in runs] == [("strip", s, "solved") for s in (0, 1, 2)]


def test_register_planners(registered) -> None:  # type: ignore[no-untyped-def]
    from harness import Planner, PlanRequest
    from harness_icmapf import ICMAPF

    calls: list[PlanRequest] = []

    class Recording(Planner):
        name = "recording"

        def plan(self, grid, request, deadline):  # type: ignore[no-untyped-def]
            calls.append(request)
            return plugins.PLANNERS.get("st-astar")().plan(grid, request, deadline)

    registered(SimpleNamespace(register_planners=hookimpl(lambda register: register(Recording))), "recording")
    assert set(plugins.PLANNERS.all()) == {"st-astar", "rl", "recording"}
    from harness import InformationLedger, SolveContext
    from harness.testing import grid, instance

    inst = instance(grid("....."), [(0, 0)], [(0, 4)])
    output = ICMAPF(planner="recording").solve(inst, SolveContext(1e18, 5, 0, InformationLedger(1)))
    assert output.status == "solved" and [(c.start, c.target) for c in calls] == [((0, 0), (0, 4))]


def test_register_policies(registered) -> None:  # type: ignore[no-untyped-def]
    import numpy as np

    from harness import Policy
    from harness.rollout import Action, RolloutSolver
    from harness.testing import grid, instance, solve

    class Eastward(Policy):
        """Every agent moves right."""

        name = "east"

        def act(self, state, ledger):  # type: ignore[no-untyped-def]
            return np.full(len(state.positions), int(Action.RIGHT))

    class EastwardSolver(RolloutSolver):
        name = "eastward"
        policy = Eastward

    def register_solvers(register):  # type: ignore[no-untyped-def]
        register(EastwardSolver)

    hooks = SimpleNamespace(register_policies=hookimpl(lambda register: register(Eastward)),
                            register_solvers=hookimpl(register_solvers))  # fmt: skip
    registered(hooks, "eastward")
    assert plugins.POLICIES.get("east") is Eastward and plugins.SOLVERS.get("eastward") is EastwardSolver
    result = CliRunner().invoke(build(), ["plugins", "east"])
    assert result.exit_code == 0 and result.stdout.startswith("policy east: Every agent moves right.")
    output = solve(EastwardSolver, instance(grid("...."), [(0, 0), (0, 1)], [(0, 2), (0, 3)])).output
    assert output.status == "solved" and output.paths == [[(0, 0), (0, 1), (0, 2)], [(0, 1), (0, 2), (0, 3)]]


def test_register_commands(registered) -> None:  # type: ignore[no-untyped-def]
    def register_commands(cli: click.Group) -> None:
        @cli.command("hello")
        def hello() -> None:
            click.echo("hello from a plugin")

    registered(SimpleNamespace(register_commands=hookimpl(register_commands)), "hello")
    group = click.Group()
    plugins.add_commands(group)
    assert CliRunner().invoke(group, ["hello"]).stdout == "hello from a plugin\n"


def test_duplicate_and_missing_names_are_refused(registered) -> None:  # type: ignore[no-untyped-def]
    class Impostor(misbehaving.Chaos):
        pass

    registered(misbehaving, "misbehaving")
    registered(SimpleNamespace(register_solvers=hookimpl(lambda register: register(Impostor))), "impostor")
    with pytest.raises(
        HarnessError,
        match=r"solver name 'chaos' is registered twice: misbehaving.Chaos and "
        r"test_plugins.test_duplicate_and_missing_names_are_refused.<locals>.Impostor",
    ):
        plugins.SOLVERS.all()
    plugins.unregister_plugin("impostor")
    registered(SimpleNamespace(register_solvers=hookimpl(lambda register: register(misbehaving.Nameless))), "anon")
    with pytest.raises(HarnessError, match="plugin anon: Nameless has no name attribute"):
        plugins.SOLVERS.all()


def test_a_misspelt_hook_fails_loudly() -> None:
    import pluggy

    with pytest.raises(pluggy.PluginValidationError):
        plugins.register_plugin(SimpleNamespace(register_solver=hookimpl(lambda register: None)), "typo")
    plugins.unregister_plugin("typo")


def test_missing_optional_dependency_makes_a_solver_unavailable(registered) -> None:  # type: ignore[no-untyped-def]
    class NeedsTorch(misbehaving.Chaos):
        name = "made-up-learned"
        requires = ("surely_not_installed_torch",)

    registered(SimpleNamespace(register_solvers=hookimpl(lambda register: register(NeedsTorch))), "made-up")
    with pytest.raises(HarnessError, match="solver made-up-learned is unavailable: needs surely_not_installed_torch"):
        plugins.SOLVERS.get("made-up-learned")
    assert plugins.SOLVERS.get("pp").name == "pp"  # everything else keeps working


# --- external plugins through entry points, in a subprocess ---------------------


def _fake_distributions(folder: Path) -> None:
    for dist, point, module, body in [
        ("harness_fake", "fake", "harness_fake_mod", "from harness import hookimpl\n"
         "from harness_pp import PrioritizedPlanning\n"
         "class Fake(PrioritizedPlanning):\n    name = 'fake'\n"
         "@hookimpl\ndef register_solvers(register):\n    register(Fake)\n"),
        ("harness_broken", "broken", "harness_broken_mod", "import surely_not_installed_torch\n"),
    ]:  # fmt: skip
        info = folder / f"{dist}-1.2.dist-info"
        info.mkdir(parents=True)
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.2\n")
        (info / "entry_points.txt").write_text(f"[harness]\n{point} = {module}\n")
        (folder / f"{module}.py").write_text(body)


def _plugins_json(folder: Path, load: str | None) -> dict[str, dict]:
    env = dict(os.environ, PYTHONPATH=str(folder))
    env.pop("HARNESS_LOAD_PLUGINS", None)
    if load is not None:
        env["HARNESS_LOAD_PLUGINS"] = load
    out = subprocess.run([sys.executable, "-m", "harness", "plugins", "--json"], env=env, capture_output=True,
                         text=True, check=True).stdout  # fmt: skip
    return {r["name"]: r for r in json.loads(out)}


def test_external_plugins_load_by_entry_point_and_the_variable_selects(tmp_path: Path) -> None:
    _fake_distributions(tmp_path)
    everything = _plugins_json(tmp_path, None)
    assert everything["fake"]["builtin"] is False and everything["fake"]["version"] == "1.2"
    assert everything["fake"]["provides"] == ["solver fake"] and everything["fake"]["hooks"] == ["register_solvers"]
    assert everything["broken"]["status"] == "unavailable: No module named 'surely_not_installed_torch'"
    assert everything["pp"]["builtin"] is True and everything["pp"]["provides"] == ["solver pp"]
    builtin = {"pp", "icmapf", "cbs", "movingai", "ledger", "dry-run", "learned", "sensing", "decentral", "turtlebot4", "rl"}
    assert set(_plugins_json(tmp_path, "")) == builtin
    assert set(_plugins_json(tmp_path, "fake")) == builtin | {"fake"}


BROKEN = {
    "exploding": "raise RuntimeError('cannot find the model weights')\n",
    "typo": "from harness import hookimpl\n@hookimpl\ndef register_solver(register):\n    pass\n",
    "faulty": "from harness import hookimpl\n@hookimpl\ndef register_solvers(register):\n    raise ValueError('bad config')\n",
    "noisy": "from harness import hookimpl\n@hookimpl\ndef register_commands(cli):\n    raise KeyError('cli')\n",
}


def test_plugins_that_fail_to_load_are_listed_and_every_other_command_works(tmp_path: Path) -> None:
    for name, body in BROKEN.items():
        info = tmp_path / f"harness_{name}-1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: harness_{name}\nVersion: 1.0\n")
        (info / "entry_points.txt").write_text(f"[harness]\n{name} = harness_{name}_mod\n")
        (tmp_path / f"harness_{name}_mod.py").write_text(body)
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    env.pop("HARNESS_LOAD_PLUGINS", None)

    def harness_cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "harness", *args], env=env, capture_output=True, text=True)

    listed = {r["name"]: r["status"] for r in json.loads(harness_cli("plugins", "--json").stdout)}
    assert (
        listed["exploding"]
        == "failed: RuntimeError: cannot find the model weights while importing harness_exploding_mod"
    )
    assert listed["typo"].startswith("failed: unknown hook 'register_solver' in plugin")
    assert listed["faulty"] == "failed: ValueError: bad config in register_solvers"
    assert listed["noisy"] == "failed: KeyError: 'cli' in register_commands"
    assert listed["pp"] == "loaded"
    helped = harness_cli("--help")
    assert helped.returncode == 0 and "Traceback" not in helped.stderr
    out = tmp_path / "r.db"
    ran = harness_cli("run", "--solver", "pp", "--dataset", "builtin", "--agents", "2", "--out", str(out), "--json")
    assert ran.returncode == 0 and json.loads(ran.stdout)["status"] == "solved", ran.stderr
    missing = harness_cli("run", "--solver", "made-up-learned", "--dataset", "builtin", "--out", str(out))
    assert missing.returncode == 2 and "Traceback" not in missing.stderr
    assert missing.stderr.strip().endswith("failed to load: exploding, faulty, noisy, typo (see `harness plugins`)")


class RaisingMeter(Meter):
    name = "fragile"
    figures = (Statistic("fragile_hops", "hops, until it breaks"),)

    def measure(self, instance, paths, ledger):  # type: ignore[no-untyped-def]
        if instance.agents > 2:
            raise ZeroDivisionError("no hops to divide by")
        return {"fragile_hops": "many"} if instance.agents == 2 else {"fragile_hops": 3}


def test_a_meter_that_raises_marks_its_figures_failed_and_the_run_is_kept(registered, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    registered(SimpleNamespace(register_meters=hookimpl(lambda register: register(RaisingMeter))), "fragile")
    out = tmp_path / "r.db"
    result = CliRunner().invoke(build(), ["run", "--solver", "pp", "--dataset", "builtin", "--map", "corridor-9x3",
                                          "--agents", "1:3", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    with ResultStore(out) as store:
        rows = {row["agents"]: row for row in store.runs()}
    assert {n: row["status"] for n, row in rows.items()} == {1: "solved", 2: "solved", 3: "solved"}
    metrics = {n: json.loads(row["metrics"]) for n, row in rows.items()}
    assert metrics[1]["fragile_hops"] == 3 and "meter_errors" not in metrics[1]
    assert metrics[2]["meter_errors"] == {"fragile": "TypeError: figure fragile_hops is 'many', not a number"}
    assert metrics[3]["meter_errors"] == {"fragile": "ZeroDivisionError: no hops to divide by"}
    assert all(isinstance(metrics[n]["information_units"], int) for n in rows)  # the other meter measured each run
    assert [rows[n]["fragile_hops"] for n in (1, 2, 3)] == [3, None, None]
    shown = CliRunner().invoke(build(), ["show", str(out), "--run", str(rows[3]["id"]), "--out", str(tmp_path / "a.svg")])
    assert shown.exit_code == 0, shown.output
    assert f"Note: meter fragile failed on run {rows[3]['id']}: ZeroDivisionError: no hops to divide by" in shown.stderr


# --- meta-tests: the plugin surface stays honest --------------------------------

HOOKS = [name for name, f in inspect.getmembers(hookspecs, inspect.isfunction) if name.startswith("register_")]


def test_every_hook_has_a_test_named_after_it() -> None:
    tests = (ROOT / "tests" / "test_plugins.py").read_text()
    assert HOOKS == ["register_commands", "register_datasets", "register_executors", "register_meters",
                     "register_planners", "register_policies", "register_solvers"]  # fmt: skip
    for hook in HOOKS:
        assert f"def test_{hook}(" in tests


def test_every_hook_is_documented_with_its_signature() -> None:
    docs = (ROOT / "CONTRIBUTING.md").read_text()
    for hook in HOOKS:
        signature = str(inspect.signature(getattr(hookspecs, hook))).replace("'", "")
        assert f"{hook}{signature}" in docs, f"{hook}{signature} missing from CONTRIBUTING.md"
