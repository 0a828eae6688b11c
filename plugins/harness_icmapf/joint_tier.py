"""S4.3, the local joint tier: joint A* for a few coupled agents over a short
window, everyone else a fixed reservation inside the window's region."""

from __future__ import annotations

from dataclasses import dataclass

from harness.model import Cell, GridMap
from harness.search import ReservationTable

from .detect import Occupancy, at, rest_time
from .joint import joint_astar
from .planner import box_cells, reserve_subpaths
from .repair import Item, Repair, Tier, Told, Workspace, manhattan


@dataclass(frozen=True)
class JointWindow:
    """S4.3's local problem: ``members`` leave their plans at ``first`` and get
    back onto them (``rejoin``: the timestep, None: at the goal) at ``targets``
    by ``last``, inside the cells ``allowed``."""

    members: tuple[int, ...]
    first: int
    last: int
    starts: tuple[Cell, ...]
    targets: tuple[Cell, ...]
    rejoin: tuple[int | None, ...]
    allowed: set[int]


class JointTier(Tier):
    """S4.3: joint A* for a few coupled agents over a short window, everyone
    else a fixed reservation inside the window's region."""

    name = "joint"
    kind = "joint-window"

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        settings = workspace.settings
        half = settings.joint_window * repair.scale
        first, end = max(0, repair.conflict.time - half), repair.conflict.time + half
        members = self._members(repair, told, workspace, half)
        window = self._window(workspace, members, first, end)
        if window is None:
            return False
        items, subpaths = self._reservations(workspace, window, end + half)
        if len(items) > settings.joint_budget * repair.scale:
            return False  # too crowded for a small local problem: nothing is disclosed
        table = ReservationTable(workspace.grid)
        reserve_subpaths(table, subpaths)
        budget = settings.joint_expansions * repair.scale
        segments = joint_astar(
            workspace.grid,
            window.starts,
            window.targets,
            first,
            table,
            window.allowed,
            end + half,
            budget,
            workspace.deadline,
        )
        if segments is None:
            return False  # the search ran in the coordinator and found nothing: nothing was given to anyone
        proposals = self._sound_proposals(workspace, window, segments)
        if proposals is None:
            return False
        workspace.disclose(repair.agent, self.kind, items)
        for m, proposal in proposals.items():
            workspace.commit(m, proposal)
        return True

    @staticmethod
    def _members(repair: Repair, told: Told, workspace: Workspace, half: int) -> list[int]:
        """The conflicting agents, plus agents the last repairs ran into if close by."""
        conflict, paths = repair.conflict, workspace.occupancy.paths
        members = [repair.agent] + [a for a in conflict.agents if a != repair.agent]
        most = workspace.settings.joint_agents + repair.scale - 1
        for extra in sorted(told.hits):
            if extra not in members and len(members) < most:
                if manhattan(at(paths[extra], conflict.time), conflict.cells[0]) <= half:
                    members.append(extra)
        return [m for m in members if m not in workspace.deferred]

    @staticmethod
    def _window(workspace: Workspace, members: list[int], first: int, end: int) -> JointWindow | None:
        """Where each member starts and rejoins its plan: at the window's end, or
        later if another member is there then; None when two need one target."""
        paths = workspace.occupancy.paths
        rejoin: list[int | None] = []
        targets: list[Cell] = []
        for m in members:
            t = end
            while t < rest_time(paths[m]) and paths[m][t] in targets:
                t += 1
            rejoin.append(None if t >= rest_time(paths[m]) else t)
            targets.append(workspace.instance.goals[m] if rejoin[-1] is None else paths[m][t])
        if len(set(targets)) < len(targets):
            return None
        spots = [at(paths[m], t) for m in members for t in range(first, end + 1)]
        margin = workspace.settings.joint_margin
        rows, cols = [r for r, _ in spots], [c for _, c in spots]
        box = (min(rows) - margin, min(cols) - margin, max(rows) + margin, max(cols) + margin)
        starts = tuple(at(paths[m], first) for m in members)
        allowed = box_cells(workspace.grid, box)
        return JointWindow(tuple(members), first, end, starts, tuple(targets), tuple(rejoin), allowed)

    @staticmethod
    def _reservations(
        workspace: Workspace, window: JointWindow, limit: int
    ) -> tuple[list[Item], list[tuple[tuple[Cell, int], ...]]]:
        """What the joint planner is given, as ledger items, and the other agents'
        states inside the region up to ``limit`` as sub-paths to reserve."""
        grid, occupancy = workspace.grid, workspace.occupancy
        items: list[Item] = []
        subpaths: list[tuple[tuple[Cell, int], ...]] = []
        for other in JointTier._in_region(occupancy, grid, window, limit):
            path = occupancy.paths[other]
            inside = tuple(
                (cell, t) for t in range(window.first, limit + 1) if grid.index(cell := at(path, t)) in window.allowed
            )
            items += [(other, r, c, t) for (r, c), t in inside]
            subpaths.append(inside)
        for m, s, g in zip(window.members[1:], window.starts[1:], window.targets[1:]):
            items += [(m, s[0], s[1], window.first), (m, g[0], g[1], window.last)]
        return items, subpaths

    @staticmethod
    def _in_region(occupancy: Occupancy, grid: GridMap, window: JointWindow, limit: int) -> list[int]:
        """The non-members inside the window's region at some timestep up to ``limit``, in index
        order: found through the occupancy index rather than by walking every plan."""
        found: set[int] = set()
        cells = [grid.cell(index) for index in window.allowed]
        for cell in cells:
            found.update(a for a, rest in occupancy.resting_at(cell).items() if rest <= limit)
            for t in range(window.first, limit + 1):
                found.update(occupancy.cells.get((cell, t), ()))
        return sorted(found - set(window.members))

    @staticmethod
    def _sound_proposals(
        workspace: Workspace, window: JointWindow, segments: list[list[Cell]]
    ) -> dict[int, list[Cell]] | None:
        """Each member's segment spliced into its plan, if every one re-simulates
        clean against everyone (the others' new plans included); else None."""
        occupancy, first = workspace.occupancy, window.first
        old = {m: occupancy.paths[m] for m in window.members}
        proposals = {}
        for m, segment, back in zip(window.members, segments, window.rejoin):
            prefix = [at(old[m], t) for t in range(first)]
            proposals[m] = prefix + segment + ([] if back is None else old[m][back + 1 :])
        for m, proposal in proposals.items():
            occupancy.replace(m, proposal)
        clean = all(
            not occupancy.collides(m, p, first, workspace.check_end(m, p, window.last, old[m]))
            for m, p in proposals.items()
        )
        for m, path in old.items():
            occupancy.replace(m, path)
        return proposals if clean else None
