"""Ticks one behaviour tree per robot; keeps unchanged subtrees across plan updates."""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees.common import Status

from appliance.design.model import Design
from appliance.execution.behaviours import CobotAction, RobotQueue, TaskContext
from appliance.execution.driver import CobotDriver, open_driver
from appliance.execution.safety.comotion import CoMotion, let_go_in_place, lower_together
from appliance.execution.safety.monitor import AcknowledgeRefused, SafetyMonitor
from appliance.execution.settings import ExecutionSettings, LivenessSettings
from appliance.execution.targets import Targets, build_targets
from appliance.execution.trees import build_branch, build_recovery
from appliance.planning.actions import ActionModel
from appliance.planning.planner import Plan
from appliance.planning.settings import TeamSettings
from appliance.state.events import RobotFailure


@dataclass(frozen=True)
class Completed:
    """A member the robots report installed."""

    component_id: str
    robots: tuple[str, ...]
    tick: int


@dataclass
class TickReport:
    """What one tick of every tree finished: installs and failures."""

    tick: int
    completed: list[Completed] = field(default_factory=list)
    failures: list[RobotFailure] = field(default_factory=list)


@dataclass
class UpdateReport:
    """What a plan update did to the trees."""

    kept: list[str] = field(default_factory=list)
    built: list[str] = field(default_factory=list)
    cancelled: list[str] = field(default_factory=list)
    retried: list[str] = field(default_factory=list)


@dataclass
class _Task:
    ctx: TaskContext
    order: int
    branches: dict[str, py_trees.composites.Sequence]


class Executor:
    """B_t^k for every robot k: update from P_t, tick, report, show."""

    def __init__(
        self,
        drivers: Mapping[str, CobotDriver],
        design: Design | None = None,
        targets: Targets | None = None,
        clock: Callable[[], float] | None = None,
        liveness: LivenessSettings | None = None,
    ) -> None:
        self.drivers = dict(drivers)
        self.queues = {robot: RobotQueue(robot) for robot in self.drivers}
        self.tasks: dict[str, _Task] = {}
        # done by the robots, not yet perceived: (component, coalition) -> plan t at completion
        self.awaiting: dict[tuple[str, frozenset[str]], int] = {}
        self._plan_t = -1
        if targets is None and design is not None:
            targets = Targets(design, {})
        self.targets = targets
        # virtual cobots count in their own clock (cycles in the simulator): barriers use it too
        own = getattr(next(iter(self.drivers.values()), None), "clock", None)
        self.clock = clock or (own if callable(own) else time.monotonic)
        self.liveness = liveness or LivenessSettings()
        self.recoveries: list[tuple[str, str]] = []  # (robot, component) recovery subtrees built
        self.tick_count = 0
        self._starts = itertools.count()
        # a co-lift whose coalition stopped while carrying: held until the crew acknowledges
        self.frozen: dict[str, _Task] = {}
        self.resolving: dict[str, CoMotion] = {}  # the crew's way out, running together
        self.safety = SafetyMonitor(self.drivers)
        self.lock = threading.RLock()  # the crew's acknowledgements come from HTTP threads

    @classmethod
    def from_settings(
        cls,
        team: TeamSettings,
        settings: ExecutionSettings,
        design: Design | None = None,
        clock: Callable[[], float] | None = None,
        seed: int = 0,
    ) -> Executor:
        """An executor with the configured driver for every robot of the team (not yet connected)."""
        drivers = {r.name: open_driver(r, settings, clock, seed) for r in team.robots}
        targets = build_targets(design, team, settings) if design is not None else None
        return cls(drivers, design, targets, clock, settings.liveness)

    def connect(self, timeout_s: float = 2.0) -> None:
        """Connect every driver (raises the driver's CobotError on failure)."""
        for driver in self.drivers.values():
            driver.connect(timeout_s)

    def close(self) -> None:
        """Halt every task (cancelling running motions) and close the drivers."""
        for cid in list(self.tasks):
            self._drop(cid, recover=False)
        for driver in self.drivers.values():
            driver.close()

    def update(self, plan: Plan) -> UpdateReport:
        """BT_Update: halt removed or reassigned tasks, retry failed ones, build only new ones."""
        with self.lock:
            return self._update(plan)

    def _update(self, plan: Plan) -> UpdateReport:
        report = UpdateReport()
        for cid in list(self.tasks):
            task = self.tasks[cid]
            coalition = plan.assignments.get(cid)
            if coalition != task.ctx.coalition and self._stopped_carrying(task):
                # replanned because a carrier stopped: nobody takes the member; held for the crew
                self._freeze(cid, self._cause(task))
                report.cancelled.append(cid)
                continue
            if coalition != task.ctx.coalition:
                self._drop(cid)
                report.cancelled.append(cid)
            elif task.ctx.reported and task.ctx.failure is not None:
                for branch in task.branches.values():
                    branch.stop(Status.INVALID)
                task.ctx.reset()
                report.retried.append(cid)
        self._plan_t = plan.t
        for queue in self.queues.values():
            queue.preempt = plan.preempt
        self.awaiting = {
            k: t for k, t in self.awaiting.items() if plan.assignments.get(k[0]) == k[1]
        }
        for cid, coalition in plan.assignments.items():
            if cid in self.frozen or cid in self.resolving:
                continue  # held by its coalition until the crew acknowledges
            order = plan.order[cid]
            existing = self.tasks.get(cid)
            if existing is not None:
                if existing.order != order:
                    existing.order = order
                    for robot, branch in existing.branches.items():
                        self.queues[robot].set_order(branch, order)
                report.kept.append(cid)
                continue
            done_at = self.awaiting.get((cid, coalition))
            if done_at is not None and not (plan.replanned and plan.t > done_at):
                continue  # installed by the robots; the state has not caught up yet
            self.awaiting.pop((cid, coalition), None)
            self._build(cid, coalition, order)
            report.built.append(cid)
        return report

    def _build(self, cid: str, coalition: frozenset[str], order: int) -> None:
        unknown = sorted(coalition - set(self.drivers))
        if unknown:
            raise KeyError(f"plan assigns {cid} to robots without a driver: {unknown}")
        poses = self.targets.for_task(cid, sorted(coalition)) if self.targets is not None else {}
        ctx = TaskContext(cid, coalition, poses, starts=self._starts)
        branches = {}
        for robot in sorted(coalition):
            branch = build_branch(robot, self.drivers[robot], ctx, self.clock,
                                  self.liveness.sync_timeout)
            self.queues[robot].enqueue(branch, ctx, order)
            branches[robot] = branch
        self.tasks[cid] = _Task(ctx, order, branches)

    def _drop(self, cid: str, recover: bool = True) -> None:
        task = self.tasks.pop(cid)
        for robot, branch in task.branches.items():
            self.queues[robot].detach(branch)
        if recover:
            self._recover(task)

    def _recover(self, task: _Task, grasping: bool = True) -> None:
        """Every robot left holding this member puts it back (or lets go where placed) first.

        grasping: also robots whose grasp was cut short (a cancel; after a failed grasp the
        retry's Move lifts the robot clear, and a later cancel still recovers it).
        """
        stuck = task.ctx.grasping if grasping else set()
        for robot in sorted(task.ctx.holding | stuck):
            recovery = build_recovery(robot, self.drivers[robot], task.ctx)
            self.queues[robot].enqueue(recovery, recovery.ctx, -1)
            self.recoveries.append((robot, task.ctx.component_id))
        task.ctx.holding.clear()
        stuck.clear()

    def adopt(self, assignments: Mapping[str, Iterable[str]]) -> list[tuple[str, str]]:
        """After a restart: a robot whose gripper still holds puts back the member it had in
        the last plan (`assignments`: component -> coalition) before it takes new work.

        Returns (robot, component) for every recovery built; a robot holding something no
        task of that plan explains is left alone (the status page shows what it holds).
        """
        adopted: list[tuple[str, str]] = []
        if self.targets is None:
            return adopted
        for robot, driver in self.drivers.items():
            held = driver.status().holding
            if not held or self.queues[robot].recovering():
                continue
            mine = [c for c, co in assignments.items() if robot in co and c in self.targets.components]
            cid = held if held in mine else (mine[0] if len(mine) == 1 else None)
            if cid is None:
                continue
            coalition = sorted(assignments[cid])
            ctx = TaskContext(cid, frozenset(coalition), self.targets.for_task(cid, coalition))
            ctx.holding.add(robot)
            self._recover(_Task(ctx, -1, {}))
            adopted.append((robot, cid))
        return adopted

    def tick(self) -> TickReport:
        """Tick every robot's tree once, open barriers, and report finished tasks."""
        with self.lock:
            return self._tick()

    def _tick(self) -> TickReport:
        self.tick_count += 1
        report = TickReport(self.tick_count)
        for queue in self.queues.values():
            queue.tick_once()
        self._resolve_step()
        # only tasks a robot has begun can open a barrier, finish or fail
        started = [(cid, t) for cid, t in self.tasks.items() if t.ctx.started is not None]
        for _, task in started:
            if len(task.branches) > 1 and task.ctx.commit():
                # a barrier opened: all members go on (Co-Install, Release) in this same cycle
                for robot in sorted(task.ctx.coalition):
                    self.queues[robot].tick_once()
        for cid, task in started:
            statuses = [b.status for b in task.branches.values()]
            if all(s is Status.SUCCESS for s in statuses):
                robots = tuple(sorted(task.ctx.coalition))
                report.completed.append(Completed(cid, robots, self.tick_count))
                self._drop(cid)
                self.awaiting[(cid, task.ctx.coalition)] = self._plan_t
            elif task.ctx.failure is not None and task.ctx.cooperative \
                    and task.ctx.holding | task.ctx.grasping:
                # a co-lift partner failed while carrying: everyone holds, nobody lets go
                why = self._cause(task)
                self._freeze(cid, why)
                robots = tuple(sorted(task.ctx.coalition))
                report.failures.append(RobotFailure(cid, robots, f"{why}; held for the crew"))
            elif task.ctx.failure is not None and not task.ctx.reported:
                if Status.RUNNING not in statuses:
                    task.ctx.reported = True
                    self._recover(task, grasping=False)
                    robot, action, reason = task.ctx.failure
                    robots = tuple(sorted(task.ctx.coalition))
                    report.failures.append(RobotFailure(cid, robots, f"{robot} {action}: {reason}"))
        self.safety.carry(self.carried())
        return report

    # -- co-lift faults: hold, then the crew's way out --------------------------------------
    def carried(self) -> dict[str, frozenset[str]]:
        """Members a coalition holds (or grasps) now, with the coalition; held ones too."""
        out = {cid: t.ctx.coalition for cid, t in self.tasks.items()
               if t.ctx.cooperative and t.ctx.holding | t.ctx.grasping}
        out.update({cid: t.ctx.coalition for cid, t in self.frozen.items()})
        return out

    def _stopped_carrying(self, task: _Task) -> bool:
        """A co-lift that holds the member while one of its robots is stopped or held."""
        ctx = task.ctx
        return ctx.cooperative and bool(ctx.holding | ctx.grasping) and any(
            self.drivers[r].held or not self.drivers[r].status().available for r in ctx.coalition)

    def _cause(self, task: _Task) -> str:
        """The first failure's root: a robot's own stop when one stopped, else the failure."""
        for robot in sorted(task.ctx.coalition):
            stop = self.safety.stops.get(robot)
            if stop is not None and stop.kind == "fault":
                return f"{robot} {stop.reason}"
        robot, action, reason = task.ctx.failure or ("?", "?", "failed")
        return f"{robot} {action}: {reason}"

    def _freeze(self, cid: str, why: str) -> None:
        """Every robot of the coalition holds (grip closed); the member waits for the crew."""
        task = self.tasks.pop(cid)
        robots = sorted(task.ctx.coalition)
        fresh = [r for r in robots if not self.drivers[r].held]
        for robot in robots:
            self.safety.hold(robot, "partner", f"co-lift of {cid} stopped ({why}): holding, grip "
                             "closed, waiting for the crew", cid, tuple(r for r in robots if r != robot))
        self.safety.note_halt(robots, fresh)
        for robot, branch in task.branches.items():
            if branch in self.queues[robot].children:
                self.queues[robot].detach(branch)
        task.ctx.failure = task.ctx.failure or ("executor", "hold", why)
        self.frozen[cid] = task

    def frozen_members(self) -> set[str]:
        """Members held by a stopped coalition (the planner must not plan them)."""
        return set(self.frozen) | set(self.resolving)

    def resolve(self, cid: str, action: str, who: str) -> str:
        """The crew's way out of a held co-lift (already PIN-checked): "lower_together" (every
        robot cleared first) or "member_taken" (the crew holds it: grippers open in place)."""
        with self.lock:
            return self._resolve(cid, action, who)

    def _resolve(self, cid: str, action: str, who: str) -> str:
        task = self.frozen.get(cid)
        if task is None:
            raise AcknowledgeRefused(cid, "no held co-lift of this member")
        robots = sorted(task.ctx.coalition)
        blocked = [f"{r} {self.drivers[r].status().why}" for r in robots
                   if not self.drivers[r].status().available]
        if blocked:
            raise AcknowledgeRefused(cid, "not cleared yet: " + "; ".join(blocked)
                                     + " (acknowledge each robot's stop first)")
        targets = {r: task.ctx.targets[r] for r in robots if r in task.ctx.targets}
        if len(targets) != len(robots):
            raise AcknowledgeRefused(cid, "no poses for every end of this member")
        if action == "lower_together":
            motion = lower_together(cid, self.drivers, targets, task.ctx.placed)
        elif action == "member_taken":
            motion = let_go_in_place(cid, self.drivers, targets)
        else:
            raise AcknowledgeRefused(cid, f"unknown action {action!r}; use lower_together or member_taken")
        self.safety.clear(set(robots), who, action)
        del self.frozen[cid]
        self.resolving[cid] = motion  # started on the next tick, every end together
        motion.task = task
        return f"{action} started for {', '.join(robots)}"

    def _resolve_step(self) -> None:
        for cid, motion in list(self.resolving.items()):
            state = motion.step()
            if state == "running":
                continue
            task = self.resolving.pop(cid).task
            if state == "failed":  # held again: the crew sees why
                self.tasks[cid] = task
                self._freeze(cid, motion.reason)
            else:
                task.ctx.holding.clear()
                task.ctx.grasping.clear()

    def busy(self) -> dict[str, str | None]:
        """The component each robot is working on (None when idle)."""
        out: dict[str, str | None] = {}
        for robot, queue in self.queues.items():
            child = queue.current_child
            running = child is not None and child.status is Status.RUNNING
            out[robot] = _component_of(self, robot, child) if running else None
        return out

    def working(self, model: ActionModel) -> dict[str, tuple[str, float]]:
        """Robot -> (task it is on, cycles it still needs by the action model), for Planner.update.

        Counts the running motion whole and every motion after it (barrier waits count 0).
        """
        out: dict[str, tuple[str, float]] = {}
        for robot, cid in self.busy().items():
            task = self.tasks.get(cid) if cid is not None else None
            branch = task.branches.get(robot) if task is not None else None
            if cid is None or branch is None:
                continue
            left = [c for c in branch.children if c.status is not Status.SUCCESS]
            out[robot] = (cid, float(model.motions_cycles(
                c.motion.kind for c in left if isinstance(c, CobotAction))))
        return out

    def unavailable(self) -> list[str]:
        """Robots that cannot take work now (pass to Planner.update(unavailable=...)).

        A robot is unavailable while its driver reports a stop, fault, lost link or no
        connection, and while it still has a member to put back (recovery pending).
        """
        return sorted(self.why_unavailable())

    def why_unavailable(self) -> dict[str, str]:
        """Robot -> one line for the crew (mode and cause), for every unavailable robot."""
        out: dict[str, str] = {}
        for robot, driver in self.drivers.items():
            status = driver.status()
            if not status.available:
                out[robot] = status.why
            elif driver.held:
                out[robot] = f"held by the box: {driver.held}"
        for cid, motion in self.resolving.items():
            for robot in motion.segments[0] if motion.segments else ():
                out.setdefault(robot, f"resolving the held co-lift of {cid}")
        return out

    def snapshot(self) -> dict[str, Any]:
        """The trees as JSON (schema 'framewright.execution/1', see show.py)."""
        from appliance.execution.show import snapshot

        return snapshot(self)

    def ascii(self) -> str:
        """The trees as text for logs."""
        from appliance.execution.show import ascii_trees

        return ascii_trees(self)


def _component_of(executor: Executor, robot: str, branch: object) -> str | None:
    for cid, task in executor.tasks.items():
        if task.branches.get(robot) is branch:
            return cid
    return None
