"""From command-line choices to the list of instances to run."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .errors import HarnessError
from .interfaces import Dataset
from .model import Instance


def parse_list(option: str, text: str) -> list[int]:
    """``10,20,30``, ``10:100:10`` (start:stop:step, stop included) or ``1:5``."""
    values: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if ":" in part:
                pieces = [int(p) for p in part.split(":")]
                if len(pieces) not in (2, 3):
                    raise ValueError
                start, stop, step = pieces[0], pieces[1], pieces[2] if len(pieces) == 3 else 1
                if step <= 0 or stop < start:
                    raise ValueError
                values.extend(range(start, stop + 1, step))
            else:
                values.append(int(part))
        except ValueError:
            raise HarnessError(f"{option} {text!r}: expected a list like 10,20,30 or 10:100:10") from None
    if any(v < 0 for v in values):
        raise HarnessError(f"{option} {text!r}: values must not be negative")
    return values


@dataclass(frozen=True)
class Selection:
    maps: Sequence[str]
    agents: Sequence[int]
    scen_type: str = "random"
    scens: Sequence[int] | None = None
    instances: int | None = None
    seed: int = 0


def instances(
    dataset: Dataset, selection: Selection, notify: Callable[[str], None] = lambda line: None
) -> list[Instance]:
    """Every instance the selection names, built up front so a bad choice fails before any run.

    Without ``--scen`` or ``--instances`` a map's first scenario is used; a map
    with no scenario files at all gets one generated instance (and a note).
    """
    if any(a < 1 for a in selection.agents):
        raise HarnessError("--agents: every agent count must be at least 1")
    result: list[Instance] = []
    for map_name in selection.maps:
        dataset.load_map(map_name)  # unknown map: fail here, naming it
        scens = selection.scens
        if scens is None and selection.instances is None:
            available = dataset.scenarios(map_name, selection.scen_type)
            scens = available[:1] or None
            if scens is None:
                for other in ("random", "even"):
                    if other != selection.scen_type and dataset.scenarios(map_name, other):
                        raise HarnessError(
                            f"map {map_name} has no {selection.scen_type} scenarios (it has {other} ones: "
                            f"--scen-type {other}), or generate instances with --instances N --seed S"
                        )
                notify(
                    f"Map {map_name} has no scenario files: generating 1 instance (seed {selection.seed}); "
                    "use --instances N --seed S for more"
                )
        if scens is not None and selection.instances is None:
            for number in scens:
                for agents in selection.agents:
                    result.append(dataset.scenario(map_name, selection.scen_type, number, agents))
        else:
            count = selection.instances if selection.instances is not None else 1
            if count < 1:
                raise HarnessError("--instances must be at least 1")
            for seed in range(selection.seed, selection.seed + count):
                for agents in selection.agents:
                    result.append(dataset.generated(map_name, agents, seed))
    return result
