"""From command-line choices to the list of instances to run."""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .errors import HarnessError
from .interfaces import Dataset
from .model import Instance

#: Largest value a list may hold: more agents than any benchmark map has cells, more scenario files than any has.
MAX_VALUE = 1_000_000
#: Most values one list may expand to; every one of them becomes runs.
MAX_VALUES = 10_000

_INTEGER = re.compile(r"\s*[+-]?[0-9]{1,18}\s*", re.ASCII)
_SHAPE = "expected a list like 10,20,30 or 10:100:10"


def parse_list(option: str, text: str) -> list[int]:
    """``10,20,30``, ``10:100:10`` (start:stop:step, stop included) or ``1:5``.

    Values run from 0 to ``MAX_VALUE`` and a list holds at most ``MAX_VALUES``
    of them; both are checked before a range is expanded.
    """
    values: list[int] = []
    for part in text.split(","):
        pieces = part.split(":")
        if len(pieces) > 3 or not all(_INTEGER.fullmatch(p) for p in pieces):
            raise HarnessError(f"{option} {text!r}: {_SHAPE}")
        numbers = [int(p) for p in pieces]
        if any(n < 0 for n in numbers):
            raise HarnessError(f"{option} {text!r}: values must not be negative")
        if max(numbers) > MAX_VALUE:
            raise HarnessError(f"{option} {text!r}: values must be at most {MAX_VALUE}")
        start = numbers[0]
        stop = numbers[1] if len(numbers) > 1 else start
        step = numbers[2] if len(numbers) > 2 else 1
        if step == 0:
            raise HarnessError(f"{option} {text!r}: {_SHAPE} (a range's step must be at least 1)")
        if stop < start:
            raise HarnessError(f"{option} {text!r}: {_SHAPE} (a range's stop must not be below its start)")
        if len(values) + (stop - start) // step + 1 > MAX_VALUES:
            raise HarnessError(f"{option} {text!r}: more than {MAX_VALUES} values")
        values.extend(range(start, stop + 1, step))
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
