"""``harness execute``: carry one plan out with an executor and report it as the
paper's hardware tables do.

The plan is a stored run (``RESULTS --run ID``), a mapf-visualizer solution
file (``--solution FILE --map FILE --scen FILE --agents N``), or one planned
now (``--solver NAME`` with ``--dataset``, ``--map``, ``--scen``, ``--agents``
naming one instance, run and stored as ``harness run`` does, into ``--out``).
Every plan is validated before anything moves. The report of a stored or
freshly planned run is stored with it (the store's ``executions`` table).

Planning messages are the ledger's disclosures: each is one message from the
coordinator to one agent (an alert with its constraints), and its items are the
run's IU. A plan read from a solution file has no ledger: both are unknown.
With ``--distributed`` the plan is made with each agent its own ROS 2 node
(IC-MAPF's ``transport=ros``), and the report adds ``planning_heard``: the
alerts and IU the agent nodes counted in the messages they received.

A fault (the executor's report is not completed) ends with exit code 1 after
the report is printed: the plan and the command were fine, the execution was not.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click
from rich.table import Table

from .. import limits, plugins
from ..campaign import run_all
from ..errors import HarnessError
from ..instances import from_scen
from ..interfaces import ExecutionReport, Executor, parse_texts
from ..ledger import InformationLedger
from ..model import Instance, Provenance, costs
from ..model import Path as AgentPath
from ..movingai import read_map, read_scen
from ..results.files import check_readable
from ..results.formats import read_visualizer
from ..results.store import ResultStore, check_writable, unpack_ledger, unpack_paths
from ..results.stored import select
from ..runner import limit_threads
from ..selection import Selection, parse_list
from ..selection import instances as instances_of
from ..validate import validate
from .live_view import LockstepView
from .output import print_table
from .run import _params

DISCOVERY_PORT = 11811
FAULT = re.compile(r"^[a-z][a-z_-]*:\d{1,9}@\d{1,9}$")


class Plan:
    """What is executed: the instance, its paths, the run's ledger and where the run is stored."""

    def __init__(
        self,
        instance: Instance,
        paths: Sequence[AgentPath],
        ledger: InformationLedger | None,
        store: Path | None = None,
        run_id: int | None = None,
        stats: str | None = None,
    ) -> None:
        self.instance, self.paths, self.ledger, self.store, self.run_id = instance, paths, ledger, store, run_id
        self.heard = _heard(json.loads(stats or "{}"))  # planned distributed: what the agent nodes counted


@click.command("execute")
@click.argument("results", required=False, type=click.Path(dir_okay=False))
@click.option("--run", "run_id", type=int, help="Execute this stored run of RESULTS.")
@click.option("--solution", type=click.Path(dir_okay=False), help="Execute a mapf-visualizer solution file.")
@click.option("--solver", help="Plan one instance now with this solver, then execute it.")
@click.option("--dataset", default="lab", show_default=True, help="Dataset of the instance planned now.")
@click.option("--map", "map_name", help="Map name to plan on; with --solution, the .map file.")
@click.option("--scen", help="Scenario number to plan; with --solution, the .scen file.")
@click.option("--scen-type", default="random", show_default=True, type=click.Choice(["random", "even"]))
@click.option("--agents", help="Robots (the scenario's first N). Default when planning: the dataset's.")
@click.option("--seed", type=int, default=0, show_default=True, help="The solver's seed.")
@click.option("--time-limit", type=float, default=60.0, show_default=True, help="Seconds for planning.")
@click.option("--memory-limit", type=int, default=4096, show_default=True, help="MB for planning (0: no cap).")
@click.option("--param", "param_pairs", multiple=True, help="Solver parameter KEY=VALUE; repeatable.")
@click.option("--out", default="results/harness.db", show_default=True, help="Results file a plan made now goes to.")
@click.option("--executor", "executor_name", default="turtlebot4", show_default=True, help="Executor plugin.")
@click.option("--executor-param", "executor_pairs", multiple=True, help="Executor option KEY=VALUE; repeatable.")
@click.option("--sim", type=click.Choice(["kinematic", "ros"]), help="Rehearse on simulated robots.")
@click.option("--live", is_flag=True, help="Execute on the real robots (with --i-am-in-the-lab and a confirmation).")
@click.option("--i-am-in-the-lab", "in_the_lab", is_flag=True, help="With --live: you are with the robots.")
@click.option("--confirm", help='With --live: the robots\' names as typed at the prompt ("robot1 robot2 ...").')
@click.option("--print-discovery-config", "discovery", is_flag=True, help="Print the lab's Discovery Server settings.")
@click.option("--robots", type=int, help="With --print-discovery-config: how many robots.")
@click.option("--server-ip", "server_ips", multiple=True, help="Discovery Server address (one, or one per robot).")
@click.option("--fault", "faults", multiple=True, help="Inject a fault KIND:ROBOT@STEP in the simulation; repeatable.")
@click.option("--distributed", is_flag=True, help="With --solver: each robot's agent plans as its own ROS 2 node.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as one JSON object.")
def command(
    results: str | None,
    run_id: int | None,
    solution: str | None,
    solver: str | None,
    dataset: str,
    map_name: str | None,
    scen: str | None,
    scen_type: str,
    agents: str | None,
    seed: int,
    time_limit: float,
    memory_limit: int,
    param_pairs: tuple[str, ...],
    out: str,
    executor_name: str,
    executor_pairs: tuple[str, ...],
    sim: str | None,
    live: bool,
    in_the_lab: bool,
    confirm: str | None,
    discovery: bool,
    robots: int | None,
    server_ips: tuple[str, ...],
    faults: tuple[str, ...],
    distributed: bool,
    as_json: bool,
) -> None:
    """Execute one plan in lockstep and print the hardware tables; exit 1 on a fault."""
    if discovery:
        click.echo(discovery_config(robots, server_ips), nl=False)
        return
    limit_threads()
    _check_mode(sim, live, faults, in_the_lab)
    executor_cls = plugins.EXECUTORS.get(executor_name)
    options = _options(executor_cls, executor_pairs, "live" if live else sim, faults)
    inputs = [
        name
        for name, given in (("RESULTS --run", results is not None or run_id is not None), ("--solution", solution))
        if given
    ]
    inputs += ["--solver"] if solver else []
    if distributed and not solver:
        raise HarnessError(
            "--distributed plans now: give --solver icmapf (a stored run or solution is planned already)"
        )
    if len(inputs) != 1:
        found = " and ".join(inputs) if inputs else "none"
        raise HarnessError(
            f"give one plan to execute: RESULTS --run ID, --solution FILE or --solver NAME (got {found})"
        )
    if solution:
        plan = _from_solution(solution, map_name, scen, agents)
    elif solver:
        param_pairs = _distributed(solver, param_pairs) if distributed else param_pairs
        planning = (dataset, map_name, scen, scen_type, agents, seed, time_limit, memory_limit)
        plan = _planned(solver, param_pairs, out, *planning)
    else:
        plan = _stored(results, run_id)
    if live:
        _confirmed(len(plan.paths), confirm)
    if plan.heard is not None and plan.ledger is not None:
        heard = plan.heard
        _say(
            f"Planned over ROS 2: the agent nodes heard {heard['planning_messages']} alerts with "
            f"{heard['information_units']} IU (the ledger: {len(plan.ledger)}, {plan.ledger.information_units})"
        )
    _say(
        f"Executing {plan.instance.provenance.label} on {executor_name} ({_mode(sim, live)}): {len(plan.paths)} robots"
    )
    executor = executor_cls()
    with LockstepView() as view:
        executor.watch = view
        report = executor.execute(plan.instance, plan.paths, options)
    summary = _summary(plan, report)
    _say(f"Finished: {summary['status']} after {report.steps} steps")
    if plan.store is not None and plan.run_id is not None:
        with ResultStore(plan.store) as store:
            store.record_execution(plan.run_id, executor_name, options, summary)
    _print(summary, as_json)
    if not report.completed:
        raise SystemExit(1)


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _mode(sim: str | None, live: bool) -> str:
    return "live" if live else f"sim {sim}"


def _check_mode(sim: str | None, live: bool, faults: tuple[str, ...], in_the_lab: bool) -> None:
    """Exactly one of ``--sim kinematic``, ``--sim ros`` and ``--live``
    (ROS 2 installed for the last two); ``--live`` only with
    ``--i-am-in-the-lab`` and no faults; well-formed ``--fault`` specs."""
    if (sim is not None) == live:
        raise HarnessError("give exactly one of --sim kinematic, --sim ros or --live")
    if live and not in_the_lab:
        raise HarnessError("--live moves real robots: add --i-am-in-the-lab to say you are with them")
    if live and faults:
        raise HarnessError("--fault is for the simulators; --live injects none")
    if sim == "ros" or live:
        _check_ros("--live" if live else "--sim ros", ("rclpy", "irobot_create_msgs"))
    for fault in faults:
        if not FAULT.match(fault):
            raise HarnessError(f"--fault {fault!r}: expected KIND:ROBOT@STEP, such as silent:2@5")


def _check_ros(mode: str, modules: tuple[str, ...]) -> None:
    """``--sim ros`` and ``--live`` need rclpy (the ros extra) and irobot_create_msgs (``harness robots setup``);
    ``--distributed`` needs rclpy."""
    import importlib.util

    for module in modules:
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            raise HarnessError(
                f"{mode} needs {module}, which is not installed: "
                "pip install 'mapf-harness[ros]', then run harness robots setup"
            )


def _confirmed(robots: int, confirm: str | None) -> None:
    """Nothing moves unless the user typed the robots' names (``--confirm`` or at the prompt of a terminal)."""
    from harness_turtlebot4.live import robot_names

    names = " ".join(robot_names(robots))
    if confirm is None:
        if not _interactive():
            raise HarnessError(f'--live: stdin is not a terminal; give --confirm "{names}" to move the robots')
        confirm = click.prompt(f"Type the robots' names to move them ({names})", default="", show_default=False)
    if " ".join(confirm.split()) != names:
        raise HarnessError(f"--live: confirmation {confirm!r} does not name the robots {names!r}; nothing moved")


def _interactive() -> bool:
    return sys.stdin.isatty()


def discovery_config(robots: int | None, server_ips: tuple[str, ...]) -> str:
    """The lab's ROS 2 Discovery Server settings: one server for all (id 0) or one per robot (robot N runs
    server id N-1); the host lists every server by id, each robot only its own, so no robot discovers
    another's topics."""
    if robots is None or robots < 1:
        raise HarnessError("--print-discovery-config needs --robots N (1 or more)")
    if len(server_ips) not in (1, robots):
        raise HarnessError(
            f"--server-ip given {len(server_ips)} times: give one (a shared server) or one per robot ({robots})"
        )
    servers = [f"{ip}:{DISCOVERY_PORT}" for ip in server_ips]
    lines = [
        f"# ROS 2 Discovery Server settings for {robots} robots, {len(servers)} server(s)",
        "# host (runs the executor):",
        "export RMW_IMPLEMENTATION=rmw_fastrtps_cpp",
        f'export ROS_DISCOVERY_SERVER="{";".join(servers)}"',
    ]
    for r in range(robots):
        server_id = r if len(servers) > 1 else 0
        lines += [
            f"# robot{r + 1}:",
            f"ROBOT_NAMESPACE=/robot{r + 1}",
            "RMW_IMPLEMENTATION=rmw_fastrtps_cpp",
            f'ROS_DISCOVERY_SERVER="{";" * server_id}{servers[server_id]}"',
        ]
        if len(servers) > 1:
            lines.append(f"# robot{r + 1} runs: fastdds discovery -i {server_id} -p {DISCOVERY_PORT}")
    return "\n".join(lines) + "\n"


def _options(cls: type[Executor], pairs: tuple[str, ...], sim: str | None, faults: tuple[str, ...]) -> dict[str, Any]:
    """The executor's options (its declared parameters), checked before any
    planning or motion: ``--executor-param`` values, the simulator chosen
    (for an executor with a ``sim`` parameter) and ``--fault`` as its ``faults``."""
    try:
        given = parse_texts(cls.parameters, _params(pairs))
    except HarnessError as error:  # its line names --param, the solver's option
        raise HarnessError(str(error).replace("--param ", "--executor-param ", 1)) from None
    if faults:
        if "faults" not in cls.parameters:
            raise HarnessError(f"--fault: executor {cls.name} takes no faults")
        given["faults"] = ",".join(faults)
    mode = cls.parameters.get("sim")
    if sim == "live" and (mode is None or "live" not in (mode.choices or ())):
        raise HarnessError(f"--live: executor {cls.name} drives no real robots")
    if sim is not None and "sim" in cls.parameters:
        given["sim"] = sim
    return cls.options(given)


def _checked(instance: Instance, paths: Sequence[AgentPath], what: str) -> Sequence[AgentPath]:
    """``paths`` when they solve ``instance``; nothing moves on an invalid plan."""
    violations = validate(instance, paths)
    if violations:
        raise HarnessError(f"{what}: not a valid plan ({violations[0]}); nothing was executed")
    return paths


def _stored(results: str | None, run_id: int | None) -> Plan:
    if results is None or run_id is None:
        raise HarnessError("give RESULTS and --run ID together to execute a stored run")
    check_readable(Path(results))
    with ResultStore(results, readonly=True) as store:
        run = select(store, run_id, False)[0]
    if run.paths is None:
        raise HarnessError(f"{results}: run {run_id} has no solution to execute (status {run.row['status']})")
    paths = _checked(run.instance, run.paths, f"{results}: run {run_id}")
    return Plan(run.instance, paths, run.ledger, Path(results), run_id, run.row["stats"])


def _heard(stats: dict[str, Any]) -> dict[str, int] | None:
    """What a run planned over ROS 2 (``transport=ros``) counted at its agent nodes; None for any other run."""
    if "alerts_heard" not in stats:
        return None
    return {"planning_messages": int(stats["alerts_heard"]), "information_units": int(stats["iu_heard"])}


def _from_solution(solution: str, map_file: str | None, scen_file: str | None, agents: str | None) -> Plan:
    if not (map_file and scen_file and agents):
        raise HarnessError("--solution needs --map FILE, --scen FILE and --agents N")
    count = limits.checked("--agents", limits.count, _integer("--agents", agents), 10**6, "agents")
    grid = read_map(map_file)
    instance = from_scen(grid, read_scen(scen_file), count, Provenance("file", grid.name, count), scen_file)
    paths = read_visualizer(solution)
    if len(paths) != count:
        raise HarnessError(f"{solution}: has {len(paths)} agents, --agents says {count}")
    return Plan(instance, _checked(instance, paths, solution), None)


def _distributed(solver: str, param_pairs: tuple[str, ...]) -> tuple[str, ...]:
    """The solver's parameters with ``transport=ros``: a solver that has no such transport cannot plan distributed."""
    transport = plugins.SOLVERS.get(solver).parameters.get("transport")
    if transport is None or "ros" not in (transport.choices or ()):
        raise HarnessError(f"--distributed: {solver} has no ROS 2 transport for its agents (icmapf has)")
    given = [pair for pair in param_pairs if pair.partition("=")[0].strip() == "transport"]
    if any(pair.partition("=")[2].strip() != "ros" for pair in given):
        raise HarnessError(f"--distributed plans with transport=ros, not --param {given[0]}")
    _check_ros("--distributed", ("rclpy",))
    return (*param_pairs, "transport=ros") if not given else param_pairs


def _integer(option: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise HarnessError(f"{option} {text!r}: expected a whole number") from None


def _planned(
    solver: str,
    param_pairs: tuple[str, ...],
    out: str,
    dataset: str,
    map_name: str | None,
    scen: str | None,
    scen_type: str,
    agents: str | None,
    seed: int,
    time_limit: float,
    memory_limit: int,
) -> Plan:
    """One instance planned and stored as ``harness run`` does (a recorded run is reused)."""
    solver_cls = plugins.SOLVERS.get(solver)
    source = plugins.DATASETS.get(dataset)()
    limit = limits.checked("--time-limit", limits.time_limit, time_limit)
    memory = limits.checked("--memory-limit", limits.memory_limit, memory_limit)
    params = solver_cls(**parse_texts(solver_cls.parameters, _params(param_pairs))).params
    selection = Selection(
        maps=[map_name or source.default_map],
        agents=parse_list("--agents", agents or source.default_agents),
        scen_type=scen_type,
        scens=parse_list("--scen", scen) if scen else None,
        seed=seed,
    )
    check_writable(out)
    chosen = instances_of(source, selection, _say)
    if len(chosen) != 1:
        raise HarnessError(f"--map, --scen and --agents name {len(chosen)} instances; execute plans one")
    with ResultStore(out) as store:
        [(row, _)] = run_all(solver_cls, params, chosen, store, limit, memory, seed, on_event=_planning)
    paths = unpack_paths(row["solution"])
    if row["status"] != "solved" or paths is None:
        raise HarnessError(f"{solver} did not solve {chosen[0].provenance.label} ({row['status']}); nothing to execute")
    return Plan(chosen[0], paths, unpack_ledger(row["ledger"]), Path(out), int(row["id"]), row["stats"])


def _planning(kind: str, instance: Instance, row: object) -> None:
    _say(f"Planning {instance.provenance.label}" if kind == "started" else f"Planned {instance.provenance.label}")


def _summary(plan: Plan, report: ExecutionReport) -> dict[str, Any]:
    """The report: the paper's hardware tables' figures for this run. An
    executor that does not report a figure (``dry-run`` has no clock or poses)
    leaves it None; its problems are the faults when it names none."""
    details = report.details
    ledger = plan.ledger
    faults = details.get("faults") or [{"problem": problem} for problem in report.problems]
    heard = {"planning_heard": plan.heard} if plan.heard is not None else {}
    return {
        **heard,
        "robots": len(plan.paths),
        "makespan": max(costs(plan.paths, plan.instance.goals), default=0),
        "planning_messages": len(ledger) if ledger is not None else None,
        "information_units": ledger.information_units if ledger is not None else None,
        "execution_messages": details.get("execution_messages", report.messages),
        "execution_time_s": details.get("execution_time_s"),
        "position_error_cm": details.get("position_error_cm"),
        "heading_error_deg": details.get("heading_error_deg"),
        "status": details.get("status", "completed" if report.completed else "fault"),
        "faults": faults,
    }


def _print(summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        click.echo(json.dumps(summary))
        return
    shown = {key: "-" if value is None else _number(value) for key, value in summary.items()}
    communication = Table(title="Communication and execution")
    quality = Table(title="Execution quality")
    for table, keys in (
        (communication, ("robots", "planning_messages", "information_units", "execution_messages", "execution_time_s")),
        (quality, ("makespan", "position_error_cm", "heading_error_deg", "status")),
    ):
        for key in keys:
            table.add_column(HEADINGS[key], justify="left" if key == "status" else "right")
        table.add_row(*(shown[key] for key in keys))
        print_table(table)
    for fault in summary["faults"]:
        click.echo(f"fault: {json.dumps(fault)}")


HEADINGS = {
    "robots": "robots",
    "planning_messages": "plan. msgs",
    "information_units": "IU",
    "execution_messages": "exec. msgs",
    "execution_time_s": "exec. time (s)",
    "makespan": "MS",
    "position_error_cm": "pos. err. (cm)",
    "heading_error_deg": "head. err. (°)",
    "status": "status",
}


def _number(value: Any) -> str:
    return f"{value:.2f}" if isinstance(value, float) else str(value)
