"""py_trees behaviours: cobot actions, the coalition sync point, and the per-robot task queue."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass, field

import py_trees
from py_trees.common import Status

from appliance.execution.driver import CobotDriver, CobotError, Motion, MotionState
from appliance.execution.targets import RobotTargets


@dataclass
class TaskContext:
    """State shared by every branch of one task: the barrier and the first failure."""

    component_id: str
    coalition: frozenset[str]
    targets: dict[str, RobotTargets] = field(default_factory=dict)
    arrived: set[str] = field(default_factory=set)
    released: bool = False
    failure: tuple[str, str, str] | None = None  # robot, action, reason
    error: CobotError | None = None  # the typed cause of the failure, when the driver gave one
    reported: bool = False
    started: int | None = None  # start sequence number of the first member to begin
    starts: Iterator[int] = field(default_factory=itertools.count, repr=False)

    @property
    def cooperative(self) -> bool:
        """Whether more than one robot carries the member."""
        return len(self.coalition) > 1

    def commit(self) -> None:
        """Open the barrier once every coalition member has arrived (end of a tick round)."""
        if not self.released and self.arrived >= self.coalition:
            self.released = True

    def reset(self) -> None:
        """Forget progress (the task is retried from its first action)."""
        self.arrived.clear()
        self.released = False
        self.failure = None
        self.error = None
        self.reported = False
        self.started = None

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
            self.task.failure = (self.robot, self.name, reason)
            self.task.error = self.refused
            self.feedback_message = reason
            return Status.FAILURE
        status = self.driver.poll(self.handle)
        if status.state is MotionState.RUNNING:
            return Status.RUNNING
        if status.state is MotionState.SUCCEEDED:
            self.handle = None
            return Status.SUCCESS
        self.handle = None
        reason = status.reason or status.state.value
        self.task.failure = (self.robot, self.name, reason)
        self.task.error = status.error
        self.feedback_message = reason
        return Status.FAILURE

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
    """Waits until every coalition member has arrived; all pass on the same tick."""

    def __init__(self, name: str, robot: str, task: TaskContext) -> None:
        super().__init__(name)
        self.robot = robot
        self.task = task

    def update(self) -> Status:
        """Arrive; succeed once the barrier is open; fail if a partner failed."""
        if self.task.failure is not None:
            return Status.FAILURE
        self.task.arrived.add(self.robot)
        return Status.SUCCESS if self.task.released else Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        """Leaving the barrier early (halt) withdraws the arrival."""
        if new_status is Status.INVALID and not self.task.released:
            self.task.arrived.discard(self.robot)


class RobotQueue(py_trees.composites.Composite):
    """A robot's root: finishes the running task, then starts the next in plan order."""

    def __init__(self, name: str) -> None:
        super().__init__(name, [])
        self.order: dict[py_trees.behaviour.Behaviour, int] = {}
        self.context: dict[py_trees.behaviour.Behaviour, TaskContext] = {}

    def enqueue(self, child: py_trees.behaviour.Behaviour, task: TaskContext, order: int) -> None:
        """Add a task subtree with its shared context and execution rank."""
        self.add_child(child)
        self.context[child] = task
        self.set_order(child, order)

    def set_order(self, child: py_trees.behaviour.Behaviour, order: int) -> None:
        """Give a task subtree its execution rank and keep children sorted by it."""
        self.order[child] = order
        self.children.sort(key=lambda c: self.order.get(c, 0))

    def detach(self, child: py_trees.behaviour.Behaviour) -> None:
        """Halt (cancelling any running action) and remove a task subtree."""
        if child.status is not Status.INVALID:
            child.stop(Status.INVALID)
        self.order.pop(child, None)
        self.context.pop(child, None)
        self.remove_child(child)
        if self.current_child is child:
            self.current_child = None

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
            if child.status is not Status.SUCCESS:
                self.status = Status.RUNNING
                yield self
                return

    def _next(self) -> py_trees.behaviour.Behaviour | None:
        running = self.current_child
        if running is not None and running in self.children and running.status is Status.RUNNING:
            return running
        for child in self.children:
            if child.status is Status.RUNNING:
                return child
        pending = [c for c in self.children if c.status is Status.INVALID]
        # Join a cooperative task a partner already began (earliest first): no wait cycles.
        joined = [(self.context[c].started, i) for i, c in enumerate(pending) if self.context[c].started is not None]
        if joined:
            return pending[min(joined)[1]]
        return pending[0] if pending else None
