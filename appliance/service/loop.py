"""The closed loop (paper Algorithm 1) with durable state, health, events and confirmations.

One `cycle()`: watchdog ping -> (sim world) -> camera -> state estimate (perception, agents only
when the evidence changed, reconciliation, fusion) -> crew confirmations -> event detection ->
frontier -> plan (only on an event) -> behaviour-tree update -> tick -> store and publish.
A failing part is reported and skipped; the loop keeps going on what still works.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any, Literal

from appliance.errors import BadInputError
from appliance.service.calibration import apply_notes
from appliance.service.health import Health
from appliance.service.hub import EventHub
from appliance.service.jsonable import to_jsonable
from appliance.service.led import StatusLed
from appliance.service.memory import trim as trim_memory
from appliance.service.notify import Notifier
from appliance.service.overlay import ConfirmationOverlay
from appliance.service.ports import Estimate, Services
from appliance.service.settings import ServiceSettings
from appliance.service.support import PART_ERRORS, StageTimer, describe_event, plan_key
from appliance.state.lumber import attend as attend_lumber
from appliance.state.store import Confirmation, Severity, Store, StoreError

log = logging.getLogger(__name__)


class ServiceLoop:
    """Runs the stages, keeps the current state, and is what the HTTP interface reads."""

    def __init__(self, settings: ServiceSettings, store: Store, services: Services,
                 design_version: int, led: StatusLed, notifier: Notifier | None = None,
                 hub: EventHub | None = None, health: Health | None = None) -> None:
        self.settings = settings
        self.store = store
        self.services = services
        self.design_version = design_version
        self.settings_site = "framewright"
        self.led = led
        self.notifier = notifier or Notifier({})
        self.hub = hub or EventHub(settings.http.event_history)
        self.health = health or Health(settings.fault_after)
        self.overlay = ConfirmationOverlay(settings.contradict_cycles)
        self.timer = StageTimer()
        self.counters: Counter[str] = Counter()
        self.lock = threading.RLock()  # guards the state below against the HTTP threads
        self.cycle_no = 0
        self.perceived: set[str] = set()
        self.people: list[list[float]] | None = None  # people seen over the frame this cycle
        self.installed: set[str] = set()
        self.state: dict[str, Any] | None = None
        self.plan: Any = None
        self.plan_json: Any = None
        self.frontier: list[str] = []
        self.misplaced: set[str] = set()
        self.occluded: dict[str, str] = {}  # hidden now -> last known status ("" unknown)
        self.robots: dict[str, Any] = {}
        self.done = False
        self.started = time.time()
        self.calibration_requested = False
        self._planned_once = False
        self.stopping = threading.Event()
        self.fleet: Any = None  # the MQTT fleet link, when site.yaml turns it on
        self.led.show("booting")

    # -- start-up ------------------------------------------------------------------------
    def resume(self) -> None:
        """Carry on from the store: last state, plan and the active confirmations."""
        found = self.store.resume()
        keeper = self.services.extra.get("pose")
        if keeper is not None and found.calibration:
            keeper.restore(found.calibration)  # verified against the first frame
        if found.design_version == self.design_version:
            self.cycle_no = found.cycle
            if found.installed is not None:
                self.perceived = set(found.installed) & set(self.services.design.ids())
                self.installed = set(self.perceived)
            self.plan_json = found.plan
            adopt = getattr(self.services.executor, "adopt", None)
            if adopt is not None and found.plan:  # a gripper that still holds: put back first
                adopt(found.plan)
            if self.services.restore is not None:
                self.services.restore(set(self.installed))
        ids = set(self.services.design.ids())
        for conf in found.confirmations:
            if conf.component_id in ids:
                self.overlay.add(conf, fresh=conf.applied_cycle is None)
        if found.installed is not None or found.confirmations:
            self.event("resumed", "info", f"resumed at cycle {self.cycle_no} with "
                       f"{len(self.installed)} installed, {len(found.confirmations)} confirmations")

    # -- events ---------------------------------------------------------------------------
    def event(self, kind: str, severity: Severity, message: str,
              data: dict[str, Any] | None = None, durable: bool = True) -> None:
        """Log, store (when durable) and publish one event."""
        level = {"info": logging.INFO, "attention": logging.WARNING,
                 "degraded": logging.WARNING, "fault": logging.ERROR}[severity]
        log.log(level, "%s: %s", kind, message)
        record: dict[str, Any] = {"kind": kind, "severity": severity, "message": message,
                                  "data": data or {}}
        if durable:
            record = self.store.add_event(kind, severity, message, data)
        self.hub.publish(kind, record, event_id=int(record["id"]) if durable else None)

    # -- crew interface (called from HTTP threads) ---------------------------------------
    def confirm(self, component_id: str, action: Literal["installed", "removed"],
                request_id: str, who: str) -> Confirmation:
        """Store a confirmation durably, then let the next cycle use it."""
        if component_id not in set(self.services.design.ids()):
            raise BadInputError("confirmation", f"unknown component_id {component_id!r}")
        conf = self.store.add_confirmation(request_id, component_id, action, who,
                                           self.design_version)
        with self.lock:
            self.overlay.add(conf)
        self.counters["confirmations"] += 1
        self.event("confirmation", "info", f"{who} confirmed {component_id} {action}",
                   conf.as_dict(), durable=False)
        return conf

    def acknowledge(self, target: str, action: str, who: str) -> str:
        """The crew's acknowledgement of a stop (PIN-checked by the caller), stored as an event
        with who and when; raises AcknowledgeRefused (nothing changed) with the reason."""
        from appliance.execution.safety.monitor import AcknowledgeRefused

        ack = getattr(self.services.executor, "acknowledge", None)
        if ack is None:
            raise AcknowledgeRefused(target, "this executor takes no acknowledgements")
        data = {"target": target, "action": action, "who": who}
        with self.lock:
            try:
                outcome = ack(target, action, who)
            except AcknowledgeRefused as exc:
                self.event("acknowledge", "attention", f"{who}: {action} {target} refused: "
                           f"{exc.reason}", {**data, "ok": False, "reason": exc.reason})
                raise
        self.event("acknowledge", "info", f"{who} acknowledged {action} {target}: {outcome}",
                   {**data, "ok": True, "outcome": outcome})
        return outcome

    def request_calibration(self) -> None:
        """Recalibrate on the next frame."""
        self.calibration_requested = True

    # -- one cycle ------------------------------------------------------------------------
    def _timed(self, stage: str, start: float) -> None:
        self.timer.add(stage, time.perf_counter() - start)

    def _read_frame(self) -> Any:
        services = self.services
        t0 = time.perf_counter()
        try:
            frame = services.camera.read(timeout_s=2.0)
        except PART_ERRORS as exc:
            if self.health.failed("camera", str(exc)):
                self.event("fault", "degraded", f"camera down: {exc}", {"part": "camera"})
            failures = self.health.parts["camera"].failures
            backoff = failures & (failures - 1) == 0 or failures % 16 == 0  # 1, 2, 4, 8, 16, 32..
            if services.reopen_camera is not None and backoff:
                try:
                    services.camera.close()
                    services.camera = services.reopen_camera()
                except PART_ERRORS as reopen_exc:
                    log.info("camera reopen failed: %s", reopen_exc)
            return None
        self._timed("camera", t0)
        if self.health.ok("camera"):
            self.event("recovered", "info", "camera back", {"part": "camera"})
        return frame

    def _estimate(self, frame: Any) -> Estimate | None:
        t0 = time.perf_counter()
        try:
            estimate = self.services.estimator.estimate(frame)
        except PART_ERRORS as exc:
            apply_notes(self, getattr(exc, "notes", []))  # a refused pose says why
            if self.health.failed("perception", str(exc)):
                self.event("fault", "degraded", f"perception failing: {exc}",
                           {"part": "perception"})
            return None
        self._timed("state", t0)
        attend_lumber(self.health, self.event, getattr(estimate, "lumber", None))
        for stage, ms in estimate.timings_ms.items():
            self.timer.add(stage, ms / 1000.0)
        if self.health.ok("perception"):
            self.event("recovered", "info", "perception back", {"part": "perception"})
        if estimate.agents_asked:
            self.counters["agent_runs"] += 1
            if estimate.fallback:
                self.counters["backend_fallbacks"] += 1
                if self.health.degraded("vlm", estimate.fallback):
                    self.event("fault", "degraded", f"VLM back-end: {estimate.fallback}",
                               {"part": "vlm", "backend": estimate.backend})
            elif self.health.ok("vlm", estimate.backend or ""):
                self.event("recovered", "info", f"back-end {estimate.backend} answers again",
                           {"part": "vlm"})
        if not estimate.calibration_ok:
            self.health.raise_attention("calibration", "calibration lost: markers not found")
        else:
            self.health.clear_attention("calibration")
        apply_notes(self, estimate.notes)  # the pose keeper: calibrations, a moved camera
        return estimate

    def _calibrate(self, frame: Any) -> None:
        self.calibration_requested = False
        if self.services.calibrate is None:
            self.event("calibration", "attention", "this camera cannot be calibrated")
            return
        try:
            t_cd, error_in = self.services.calibrate(frame)
        except PART_ERRORS as exc:
            self.health.raise_attention("calibration", f"calibration failed: {exc}")
            self.event("calibration", "attention", f"calibration failed: {exc}")
            return
        self.store.add_calibration(t_cd, error_in, "request", self.design_version)
        self.health.clear_attention("calibration")
        self.event("calibration", "info", f"calibrated, error {error_in:.2f} in",
                   {"error_in": error_in})

    def _overlay(self, observed: bool) -> tuple[set[str], set[str]]:
        with self.lock:
            result = self.overlay.apply(self.perceived, observed=observed)
        for conf in result.applied:
            self.store.set_confirmation_status(conf.id, "active", applied_cycle=self.cycle_no)
        for conf in result.contradicted:
            self.store.set_confirmation_status(conf.id, "contradicted")
            key = f"contradiction:{conf.component_id}"
            message = (f"perception contradicts the confirmation that {conf.component_id} is "
                       f"{conf.action} for {self.settings.contradict_cycles} cycles; "
                       "please check it")
            self.health.raise_attention(key, message)
            self.event("attention", "attention", message, conf.as_dict())
        for cid in list(self.health.attention):
            if cid.startswith("contradiction:") and cid.split(":", 1)[1] in self.overlay.active:
                self.health.clear_attention(cid)  # re-confirmed by the crew
        return result.installed, {c.component_id for c in result.applied + result.contradicted}

    def _plan_and_execute(self, installed: set[str], previous: set[str],
                          confirmed: set[str]) -> None:
        services = self.services
        ids = set(services.design.ids())
        t0 = time.perf_counter()
        event = services.detect_event(ids - previous, ids - installed, self.plan, confirmed)
        self.frontier = sorted(set(services.frontier(installed)) - self.misplaced)
        self._timed("event", t0)
        t0 = time.perf_counter()
        frozen = getattr(services.executor, "frozen_members", None)
        held = self.misplaced | (frozen() if frozen is not None else set())
        feasibility = getattr(services.executor, "feasibility", None)
        working = getattr(services.executor, "working", None)  # robot -> (task, cycles left)
        hint = working(services.planner.model) if working is not None else None
        if feasibility is not None:  # people seen over the frame, robots out of service
            people, unavailable = feasibility(self.people)
            plan = services.planner.update(installed, event, occupancy=people,
                                           unavailable=unavailable, held=held,
                                           working=hint)
        else:
            plan = services.planner.update(installed, event, held=held, working=hint)
        self._timed("plan", t0)
        plan_json = to_jsonable(plan)
        changed = plan_key(plan_json) != plan_key(self.plan_json) or self.plan is None
        self.plan = plan
        if changed:
            with self.lock:
                self.plan_json = plan_json
            self.store.add_plan(self.cycle_no, plan_json, self.design_version)
            if event is not None and self._planned_once:
                self.counters["replans"] += 1
                self.event("replan", "info", f"replanned after {describe_event(event)}",
                           {"event": to_jsonable(event)})
            services.executor.update(plan)
        self._planned_once = True
        t0 = time.perf_counter()
        try:
            services.executor.tick()
            self.robots = to_jsonable(services.executor.snapshot())
        except PART_ERRORS as exc:
            if self.health.failed("cobots", str(exc)):
                self.event("fault", "degraded", f"cobots not answering: {exc}", {"part": "cobots"})
            return
        finally:
            self._timed("execute", t0)
        self._cobot_health()

    def _cobot_health(self) -> None:
        faulty = {name: r.get("fault") for name, r in self._robot_items() if r.get("fault")}
        if faulty:
            if self.health.failed("cobots", "; ".join(f"{n}: {f}" for n, f in faulty.items())):
                self.event("fault", "degraded", f"cobots faulty: {sorted(faulty)}",
                           {"part": "cobots"})
        elif self.health.ok("cobots"):
            self.event("recovered", "info", "cobots answering", {"part": "cobots"})

    def _robot_items(self) -> list[tuple[str, dict[str, Any]]]:
        robots = self.robots.get("robots", self.robots) if isinstance(self.robots, dict) else {}
        if isinstance(robots, list):
            return [(str(r.get("name", i)), r) for i, r in enumerate(robots) if isinstance(r, dict)]
        return [(str(k), v) for k, v in robots.items() if isinstance(v, dict)]

    def cycle(self) -> None:
        """One iteration of Algorithm 1."""
        t_cycle = time.perf_counter()
        self.notifier.watchdog()
        with self.lock:
            self.cycle_no += 1
        if self.services.before_cycle is not None:
            self.services.before_cycle(self.cycle_no)
        frame = self._read_frame()
        estimate = self._estimate(frame) if frame is not None else None
        if frame is not None and self.calibration_requested:
            self._calibrate(frame)
        previous = set(self.installed)
        if estimate is not None:
            with self.lock:
                self.perceived = set(estimate.state.known_installed())
        self.people = estimate.people if estimate is not None else None
        if estimate is not None:  # boards lying far off their footprints: the crew fixes them
            self.misplaced = {c.component_id for c in estimate.state.components
                              if c.match_status == "misplaced"}
            self.occluded = {c.component_id: str(getattr(c, "last_known", "") or "")
                             for c in estimate.state.components if c.status == "occluded"}
        installed, confirmed = self._overlay(observed=estimate is not None)
        self._plan_and_execute(installed, previous, confirmed)
        with self.lock:
            self.installed = installed
            if estimate is not None:
                self.state = self._state_json(estimate, installed)
            ids = set(self.services.design.ids())
            self.done = ids <= installed
        if installed != previous or self.state is not None and self.cycle_no == 1:
            self.store.add_state(self.cycle_no, sorted(installed), self.state or {},
                                 self.design_version)
        self.store.mark_cycle(self.cycle_no)  # also proves the store is still writable
        self.health.booting = False
        if self.health.ok("store"):
            self.event("recovered", "info", "store writable again", {"part": "store"})
        self.led.show(self.health.led_pattern())
        trim_memory()
        self._timed("cycle", t_cycle)
        summary = {"cycle": self.cycle_no, "installed": len(installed),
                   "total": len(self.services.design.ids()), "frontier": self.frontier,
                   "health": self.health.overall(), "done": self.done}
        self.hub.publish("cycle", summary)
        self.notifier.status(f"cycle {self.cycle_no}: {len(installed)}/{summary['total']} "
                             f"installed, {self.health.overall()}")

    def _state_json(self, estimate: Estimate, installed: set[str]) -> dict[str, Any]:
        """state.json (contracts.md) after confirmations, with who decided each component."""
        state = to_jsonable(estimate.state)
        for comp in state.get("components", []):
            cid = comp["component_id"]
            conf = self.overlay.active.get(cid)
            hidden = comp.get("status") == "occluded" and conf is None
            comp["status"] = ("occluded" if hidden else
                              "installed" if cid in installed else "uninstalled")
            if conf is not None:
                comp["confirmed"] = conf.action
        ids = self.services.design.ids()
        hidden = {c["component_id"] for c in state.get("components", []) if c["status"] == "occluded"}
        state["installed"] = [c for c in ids if c in installed and c not in hidden]
        state["uninstalled"] = [c for c in ids if c not in installed and c not in hidden]
        return dict(state)

    # -- what the HTTP interface reads ----------------------------------------------------
    def assignments(self) -> dict[str, str]:
        """component id -> the robots assigned to it in the plan in force."""
        plan = self.plan_json if isinstance(self.plan_json, dict) else {}
        out: dict[str, str] = {}
        for item in plan.get("assignments", []) or []:
            if isinstance(item, dict) and "component_id" in item:
                robots = item.get("robots") or []
                out[item["component_id"]] = "+".join(str(r).replace("cobot_", "c") for r in robots)
        return out

    def status(self) -> dict[str, Any]:
        """The summary the status page shows."""
        design = self.services.design
        with self.lock:
            ids = design.ids()
            by_id = design.by_id()
            return {
                "site": self.settings_site, "design": design.frame_id,
                "wall_name": design.wall_name, "design_version": self.design_version,
                "cycle": self.cycle_no, "done": self.done, "health": self.health.overall(),
                "led": self.led.pattern, "uptime_s": round(time.time() - self.started, 1),
                "installed": [c for c in ids if c in self.installed],
                "uninstalled": [c for c in ids if c not in self.installed],
                "frontier": list(self.frontier), "assignments": self.assignments(),
                "misplaced": sorted(self.misplaced),
                "occluded": dict(sorted(self.occluded.items())),
                "calibration": self._calibration_summary(),
                "confirmed": {c: v.action for c, v in self.overlay.active.items()},
                "robots": self.robots, "attention": dict(self.health.attention),
                "components": [{"component_id": c, "type": by_id[c].type} for c in ids],
            }

    def _calibration_summary(self) -> dict[str, Any] | None:
        """The calibration in force (source, error bound, when), for the status page."""
        try:
            cal = self.store.calibration()
        except StoreError:
            return None
        if cal is None:
            return None
        return {k: cal[k] for k in ("source", "error_in", "created")}

    # -- running --------------------------------------------------------------------------
    def run(self, stop: threading.Event, max_cycles: int | None = None,
            until_done: bool = False, after_cycle: Callable[[], None] | None = None,
            between: Callable[[], None] | None = None) -> int:
        """Cycle at the configured rate until stopped; returns the number of cycles run."""
        period = 1.0 / self.settings.loop_hz
        ran = 0
        self.notifier.ready(f"running design version {self.design_version}")
        while not stop.is_set():
            start = time.monotonic()
            try:
                self.cycle()
            except StoreError as exc:  # disk full, read-only: nothing may be acted on unstored
                self.health.failed("store", str(exc))
                self.health.parts["store"].status = "down"  # critical at the first failure
                self.led.show("fault")
                self.event("fault", "fault", f"store not writable: {exc}", durable=False)
            ran += 1
            if after_cycle is not None:
                after_cycle()
            if max_cycles is not None and ran >= max_cycles:
                break
            if until_done and self.done and self._robots_idle():
                self.event("done", "info", f"frame complete after {self.cycle_no} cycles")
                break
            if between is not None:
                between()
            stop.wait(max(0.0, period - (time.monotonic() - start)))
        return ran

    def switch_design(self, services: Services, version: int) -> None:
        """A new design version is in force: new stages, state from scratch, old plan dropped."""
        old = self.services
        try:
            old.close()
        except PART_ERRORS as exc:
            log.error("closing the old stages failed: %s", exc)
        with self.lock:
            self.services, self.design_version = services, version
            self.perceived, self.installed, self.state = set(), set(), None
            self.plan, self.plan_json, self.frontier, self._planned_once = None, None, [], False
            dropped = self.overlay.drop_unknown(set(services.design.ids()))
            self.done = False
        for conf in dropped:
            self.store.set_confirmation_status(conf.id, "superseded")
        self.event("design", "info", f"design version {version} ({services.design.frame_id}) "
                   "in force", {"version": version, "frame_id": services.design.frame_id})

    def _robots_idle(self) -> bool:
        return all(not r.get("busy") for _, r in self._robot_items())

    def shutdown(self) -> None:
        """Clean stop: robots told to stop, camera released, LED off, store closed."""
        self.notifier.stopping()
        try:
            self.services.close()
        except PART_ERRORS as exc:
            log.error("stopping the robots failed: %s", exc)
        self.event("stopped", "info", "service stopped cleanly")
        self.led.close()
        self.store.close()
