"""The action model: how long a task takes, and what cancelling or reassigning it costs.

One model for the task-level simulator, the virtual cobots, the executor's timing and the
exact optimum (`plan optimal`). A robot runs a task as Move -> Pick -> Install alone, or
Move -> Co-Pick -> Sync -> Co-Install -> Placed -> Release in a coalition (partners pass each
barrier on the same tick). Each motion lasts a whole number of loop cycles (its duration
rounded up; a zero-length Release ends in the cycle it starts), the next motion starts in
the cycle the previous one ends, and a member is seen installed one cycle after it is
installed (perception lag), so a dependent task can start then.

Cancelling or reassigning a task loses everything done on it, in every phase: the new
coalition starts from Move. What the interrupted robot does before it takes new work
depends on where it was:
- travelling to the stock (Move): it just stops; the travel is lost;
- grasping at the stock (Pick or Co-Pick running): the gripper may already be closed on the
  member, so it lets go where it is (Release at the pick pose), then Retreats (home pose);
- holding the member (carrying it, waiting at the lift barrier, placing it): Put-Back
  (carry it back to the stock and let go), then Retreat;
- its end already placed in a coalition (waiting for the partners, or releasing): Release
  where it lies, then Retreat.
The executor's recovery subtrees (appliance.execution.trees.build_recovery) run exactly these
motions; tests/planning/test_actions.py holds the two together.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from pydantic import BaseModel, ConfigDict, Field

TASK_STEPS = ("move", "pick", "install")
COOP_STEPS = ("move", "co_pick", "co_install", "release")
GRASPS = frozenset({"pick", "co_pick"})  # once one has finished, the robot holds the member
LETS_GO = frozenset({"install", "release"})  # once one has finished, it holds nothing
PERCEPTION_LAG_CYCLES = 1  # an installed member is seen in the next cycle's state


class ActionDurations(BaseModel):
    """How long each cobot action takes (cycles in the simulator, seconds live)."""

    model_config = ConfigDict(extra="forbid")

    move: float = Field(1.0, gt=0, le=3600, description="travel to the lumber stack and back")
    pick: float = Field(1.0, gt=0, le=3600, description="pick one member alone")
    install: float = Field(1.0, gt=0, le=3600, description="place and fasten one member alone")
    co_pick: float = Field(1.0, gt=0, le=3600, description="pick a member together")
    co_install: float = Field(1.0, gt=0, le=3600, description="place a member together")
    release: float = Field(
        0.0, ge=0, le=3600, description="let go of a placed co-carried member and rise (0 = at once)"
    )
    put_back: float = Field(1.0, gt=0, le=3600, description="put a held member back (recovery)")
    retreat: float = Field(1.0, gt=0, le=3600, description="go to the home pose (recovery)")

    def of(self, kind: str) -> float:
        """The duration of one motion kind (move, pick, install, co_pick, co_install, ...)."""
        if kind not in type(self).model_fields:
            raise ValueError(f"unknown motion kind {kind!r}; use one of {tuple(type(self).model_fields)}")
        return float(getattr(self, kind))


class ActionModel:
    """Task durations and reassignment costs in whole loop cycles, from ActionDurations."""

    def __init__(self, durations: ActionDurations | None = None) -> None:
        self.durations = durations or ActionDurations()
        self.lag = PERCEPTION_LAG_CYCLES

    def cycles(self, kind: str) -> int:
        """Cycles one motion occupies the robot (its duration rounded up; 0 stays 0)."""
        return max(0, math.ceil(self.durations.of(kind) - 1e-9))

    @staticmethod
    def steps(cooperative: bool) -> tuple[str, ...]:
        """The motions of one robot's part of a task."""
        return COOP_STEPS if cooperative else TASK_STEPS

    def task_cycles(self, cooperative: bool) -> int:
        """Cycles from the first Move to the end of the task when nobody waits."""
        return sum(self.cycles(k) for k in self.steps(cooperative))

    def approach_cycles(self) -> int:
        """Cycles of a coalition member's own part before the lift barrier (Move + Co-Pick)."""
        return self.cycles("move") + self.cycles("co_pick")

    @staticmethod
    def holding(finished: Iterable[str]) -> bool:
        """Whether a robot holds the member, given the motions of the task it has finished."""
        done = set(finished)
        return bool(done & GRASPS) and not done & LETS_GO

    @staticmethod
    def recovery(holding: bool, placed: bool = False, grasping: bool = False) -> tuple[str, ...]:
        """The motions a robot runs after its task is cancelled, before it takes new work.

        holding: it has the member in the gripper; placed: its end is already at the place
        pose; grasping: its Pick (Co-Pick) was running (the gripper may have closed on it).
        """
        if holding:
            return ("release" if placed else "put_back", "retreat")
        return ("release", "retreat") if grasping else ()

    @classmethod
    def interrupted(cls, finished: Iterable[str], running: str | None) -> tuple[str, ...]:
        """The recovery of a robot stopped in `running` after it finished `finished`."""
        done = set(finished)
        placed = "co_install" in done
        return cls.recovery(cls.holding(done), placed, running in GRASPS)

    def recovery_cycles(self, holding: bool, placed: bool = False, grasping: bool = False) -> int:
        """Cycles the recovery occupies the robot."""
        return self.motions_cycles(self.recovery(holding, placed, grasping))

    def motions_cycles(self, kinds: Iterable[str]) -> int:
        """Cycles a run of motions occupies the robot."""
        return sum(self.cycles(k) for k in kinds)

    def cancel_cost(self, spent: int, holding: bool, placed: bool = False, grasping: bool = False) -> int:
        """Robot-cycles one robot loses when its task is cancelled: work spent plus recovery."""
        return spent + self.recovery_cycles(holding, placed, grasping)

    def summary(self) -> str:
        """One line stating the model (printed with the planning tables)."""
        single = self.task_cycles(False)
        coop = self.task_cycles(True)
        back = self.recovery_cycles(True)
        let_go = self.recovery_cycles(False, grasping=True)
        worst = single - self.cycles("install") + back
        return (
            f"action model: a task takes {single} cycles alone, {coop} together (+ waits at the "
            f"sync point); a member is seen {self.lag} cycle after it is installed; a cancelled "
            f"or reassigned task loses its progress in every phase, a robot interrupted while "
            f"grasping spends {let_go} cycles on Let-go + Retreat, one holding the member "
            f"{back} cycles on Put-Back + Retreat (up to {worst} robot-cycles lost per robot)"
        )
