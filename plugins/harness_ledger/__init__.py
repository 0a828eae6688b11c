"""The ``ledger`` meter: Information Units from a run's information ledger.

Besides the total (the paper's figure) it reports IU by kind and per agent:
the mean and the maximum received, and the maximum disclosed *about* one agent,
so the privacy of the most exposed agent is visible, not only the total.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from harness import InformationLedger, Instance, Meter, Statistic, hookimpl
from harness.model import Path

__version__ = "0.1.0"


class LedgerMeter(Meter):
    name = "ledger"
    figures = (
        Statistic(
            "information_units",
            "Information Units received, summed over agents (the paper's IU)",
            label="IU",
            log=True,
            axis="information units",
        ),
        Statistic("iu_by_kind", "IU by disclosure kind", breakdown=True, prefix="iu"),
        Statistic("iu_per_agent_mean", "mean IU one agent received", label="IU/agent"),
        Statistic("iu_per_agent_max", "most IU one agent received", label="IU max"),
        Statistic("iu_exposed_max", "most IU disclosed about one agent", label="exposed max"),
        Statistic("disclosures", "disclosures recorded in the ledger"),
    )

    def measure(self, instance: Instance, paths: Sequence[Path] | None, ledger: InformationLedger) -> dict[str, Any]:
        agents = max(instance.agents, 1)
        received = np.zeros(agents, dtype=np.int64)
        exposed = np.zeros(agents, dtype=np.int64)
        by_kind: dict[str, int] = {}
        for disclosure in ledger:
            count = disclosure.information_units
            received[disclosure.recipient] += count
            by_kind[disclosure.kind] = by_kind.get(disclosure.kind, 0) + count
            about = disclosure.items[:, 0]
            named = about[about >= 0]
            if named.size:
                exposed += np.bincount(named, minlength=agents)[:agents]
        return {
            "information_units": int(received.sum()),
            "iu_by_kind": dict(sorted(by_kind.items())),
            "iu_per_agent_mean": float(received.mean()),
            "iu_per_agent_max": int(received.max()),
            "iu_exposed_max": int(exposed.max()),
            "disclosures": len(ledger),
        }


@hookimpl
def register_meters(register: Callable[[type[Meter]], None]) -> None:
    register(LedgerMeter)
