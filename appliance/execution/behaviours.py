"""py_trees behaviours: cobot actions, coalition barriers with timeouts, recovery, the task queue."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import py_trees
from py_trees.common import Status

from appliance.execution.driver import (
    CobotDriver,
    CobotError,
    CobotTimeoutError,
    Motion,
    MotionState,
)
from appliance.execution.targets import RobotTargets

#: the barriers of a cooperative task: lift together, and all placed before anyone lets go
BARRIERS = ("lift", "placed")


@dataclass
class Barrier:
    """Who arrived, whether it opened, and when the first member arrived (clock units)."""

    arrived: set[str] = field(default_factory=set)
    released: bool = False
    since: float | None = None


@dataclass
class TaskContext:
    """State shared by every branch of one task: barriers, who holds the member, the first failure."""

    component_id: str
    coalition: frozenset[str]
    targets: dict[str, RobotTargets] = field(default_factory=dict)
    barriers: dict[str, Barrier] = field(default_factory=lambda: {b: Barrier() for b in BARRIERS})
    holding: set[str] = field(default_factory=set)  # robots with the member in the gripper
    grasping: set[str] = field(default_factory=set)  # robots whose grasp began and has not ended
    placed: set[str] = field(default_factory=set)  # robots whose end of it is at the place pose
    failure: tuple[str, str, str] | None = None  # robot, action, reason
    error: CobotError | None = None  # the typed cause of the failure, when the driver gave one
    reported: bool = False
    started: int | None = None  # start sequence number of the first member to begin
    starts: Iterator[int] = field(default_factory=itertools.count, repr=False)

    @property
    def cooperative(self) -> bool:
        """Whether more than one robot carries the member."""
        return len(self.coalition) > 1

    @property
    def released(self) -> bool:
        """Whether the lift barrier opened (every member picked and ready)."""
        return self.barriers["lift"].released

    @property
    def arrived(self) -> set[str]:
        """Members waiting at (or past) the lift barrier."""
        return self.barriers["lift"].arrived

    def commit(self) -> bool:
        """Open every barrier all members reached (end of a tick round); True if one opened now."""
        opened = False
        for barrier in self.barriers.values():
            if not barrier.released and barrier.arrived >= self.coalition:
                barrier.released = opened = True
        return opened

    def reset(self) -> None:
        """Forget progress (the task is retried from its first action)."""
        self.barriers = {b: Barrier() for b in BARRIERS}
        self.holding.clear()
        self.grasping.clear()
        self.placed.clear()
        self.failure = None
        self.error = None
        self.reported = False
        self.started = None

    def fail(self, robot: str, action: str, reason: str, error: CobotError | None = None) -> None:
        """Record the first failure (partners abort on their next update)."""
        if self.failure is None:
            self.failure = (robot, action, reason)
            self.error = error

    def mark_started(self) -> None:
        """Record that a member began this task (partners then join it before anything else)."""
        if self.started is None:
            self.started = next(self.starts)


class CobotAction(py_trees.behaviour.Behaviour):
    """One motion on one cobot: started in initialise, polled in update, cancelled on halt."""

    def __init__(self, name: str, robot: str, driver: CobotDriver, motion: Motion, task: TaskContext) -> None:
        super().__init__(name)
        self.robot = robot
        self.driver = driver
        self.motion = motion
        self.task = task
        self.handle: int | None = None
        self.refused: CobotError | None = None
        self.cancelled = 0

    def initialise(self) -> None:
        """Start the motion (returns at once); a refusal fails the action on its first update."""
        self.task.mark_started()
        self.refused = None
        if self.motion.grip == "close":  # the gripper may close on the member from now on
            self.task.grasping.add(self.robot)
        try:
            self.handle = self.driver.start(self.motion)
        except CobotError as exc:
            self.handle, self.refused = None, exc

    def update(self) -> Status:
        """Poll the cobot; a partner's failure aborts this branch too."""
        if self.task.failure is not None:
            self._cancel()
            return Status.FAILURE
        if self.refused is not None or self.handle is None:
            reason = self.refused.message if self.refused is not None else "not started"
            self.task.fail(self.robot, self.name, reason, self.refused)
            self.feedback_message = reason
            return Status.FAILURE
        status = self.driver.poll(self.handle)
        if status.state is MotionState.RUNNING:
            return Status.RUNNING
        self.handle = None
        if status.state is MotionState.SUCCEEDED:
            self._gripped()
            return Status.SUCCESS
        reason = status.reason or status.state.value
        self.task.fail(self.robot, self.name, reason, status.error)
        self.feedback_message = reason
        return Status.FAILURE

    def _gripped(self) -> None:
        grip, kind = self.motion.grip, self.motion.kind
        if grip == "close":
            self.task.holding.add(self.robot)
            self.task.grasping.discard(self.robot)
        elif grip == "open":
            self.task.holding.discard(self.robot)
        if kind in ("install", "co_install"):
            self.task.placed.add(self.robot)

    def terminate(self, new_status: Status) -> None:
        """Halted while running (task cancelled or reassigned): tell the cobot to stop."""
        if new_status is Status.INVALID:
            self._cancel()

    def _cancel(self) -> None:
        if self.handle is not None:
            self.driver.cancel(self.handle)
            self.cancelled += 1
            self.handle = None


class SyncPoint(py_trees.behaviour.Behaviour):
    """Waits until every coalition member has arrived; all pass on the same tick; times out."""

    def __init__(self, name: str, robot: str, task: TaskContext, barrier: str = "lift",
                 timeout: float = float("inf"), clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(name)
        self.robot = robot
        self.task = task
        self.barrier = barrier
        self.timeout = timeout
        self.clock = clock

    def update(self) -> Status:
        """Arrive; succeed once the barrier is open; fail if a partner failed or never came."""
        if self.task.failure is not None:
            return Status.FAILURE
        barrier = self.task.barriers[self.barrier]
        barrier.arrived.add(self.robot)
        if barrier.released:
            return Status.SUCCESS
        now = self.clock()
        if barrier.since is None:
            barrier.since = now
        if now - barrier.since >= self.timeout:
            missing = sorted(self.task.coalition - barrier.arrived)
            reason = f"{self.barrier} sync timeout: {', '.join(missing)} not there after {self.timeout:g}"
            self.task.fail(self.robot, self.name, reason,
                           CobotTimeoutError(self.robot, reason, "sync", self.timeout))
            self.feedback_message = reason
            return Status.FAILURE
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        """Leaving the barrier early (halt) withdraws the arrival."""
        barrier = self.task.barriers[self.barrier]
        if new_status is Status.INVALID and not barrier.released:
            barrier.arrived.discard(self.robot)


class Recovery(py_trees.composites.Sequence):
    """Hold, then put the member back (stock, or let go where it lies placed), then retreat.

    Runs before the robot takes new work. A robot that cannot move now (stopped, lost)
    keeps this subtree pending; it runs once the robot is available again.
    """

    def __init__(self, robot: str, driver: CobotDriver, ctx: TaskContext,
                 children: list[py_trees.behaviour.Behaviour]) -> None:
        super().__init__(name=f"recover {ctx.component_id}", memory=True, children=children)
        self.robot = robot
        self.driver = driver
        self.ctx = ctx

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """Wait (RUNNING) while the robot is unavailable; retry from the start after a failure."""
        if self.status is Status.FAILURE:
            self.stop(Status.INVALID)
            self.ctx.failure = None
        if not self.driver.status().available or self.driver.held:
            self.status = Status.RUNNING
            why = self.driver.held or self.driver.status().why
            self.feedback_message = f"waiting for {self.robot}: {why}"
            yield self
            return
        yield from super().tick()


class RobotQueue(py_trees.composites.Composite):
    """A robot's root: recovery first, then the running task, then the next in plan order."""

    def __init__(self, name: str) -> None:
        super().__init__(name, [])
        self.order: dict[py_trees.behaviour.Behaviour, int] = {}
        self.context: dict[py_trees.behaviour.Behaviour, TaskContext] = {}
        self.recoveries: list[Recovery] = []
        #: the plan lets a robot still travelling (Move) for a task of its own turn to a better one
        self.preempt = False
        self.preempted: list[str] = []  # components whose travel was dropped this way (in order)

    def enqueue(self, child: py_trees.behaviour.Behaviour, task: TaskContext, order: int) -> None:
        """Add a task subtree with its shared context and execution rank."""
        self.add_child(child)
        self.context[child] = task
        if isinstance(child, Recovery):
            self.recoveries.append(child)
        self.set_order(child, order)

    def set_order(self, child: py_trees.behaviour.Behaviour, order: int) -> None:
        """Give a task subtree its execution rank and keep children sorted by it."""
        self.order[child] = order
        self.children.sort(key=lambda c: (not isinstance(c, Recovery), self.order.get(c, 0)))

    def detach(self, child: py_trees.behaviour.Behaviour) -> None:
        """Halt (cancelling any running action) and remove a task subtree."""
        if child.status is not Status.INVALID:
            child.stop(Status.INVALID)
        self.order.pop(child, None)
        self.context.pop(child, None)
        if child in self.recoveries:
            self.recoveries.remove(child)
        self.remove_child(child)
        if self.current_child is child:
            self.current_child = None

    def recovering(self) -> bool:
        """Whether a recovery subtree is still to run."""
        return bool(self.recoveries)

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """Tick the running task; when it succeeds, start the next pending one."""
        while True:
            child = self._next()
            if child is None:
                self.current_child = None
                self.status = Status.SUCCESS
                yield self
                return
            self.current_child = child
            yield from child.tick()
            if child.status is Status.SUCCESS and child in self.recoveries:
                self.detach(child)
                continue
            if child.status is not Status.SUCCESS:
                self.status = Status.RUNNING
                yield self
                return

    def _better(self, running: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour | None:
        """A better-ordered task of its own to turn to, if the robot only travels for this one alone.

        The travel is lost (ActionModel: a Move just stops); the task stays queued with the
        same coalition, so the plan is unchanged.
        """
        if not self.preempt or self.context[running].cooperative:
            return None
        first = running.children[0] if isinstance(running, py_trees.composites.Sequence) else None
        if first is None or first.status is not Status.RUNNING or not isinstance(first, CobotAction) \
                or first.motion.kind != "move":
            return None
        rank = self.order.get(running, 0)
        better = [c for c in self.children if c.status is Status.INVALID
                  and self.order.get(c, 0) < rank and not self.context[c].cooperative]
        if not better:
            return None
        running.stop(Status.INVALID)
        self.preempted.append(self.context[running].component_id)
        return min(better, key=lambda c: self.order.get(c, 0))

    def _next(self) -> py_trees.behaviour.Behaviour | None:
        if self.recoveries:
            return self.recoveries[0]
        running = self.current_child
        if running is not None and running in self.children and running.status is Status.RUNNING:
            return self._better(running) or running
        for child in self.children:
            if child.status is Status.RUNNING:
                return child
        pending = [c for c in self.children if c.status is Status.INVALID]
        # Join a cooperative task a partner already began (earliest first): no wait cycles.
        joined = [(self.context[c].started, i) for i, c in enumerate(pending) if self.context[c].started is not None]
        if joined:
            return pending[min(joined)[1]]
        return pending[0] if pending else None
