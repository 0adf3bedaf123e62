"""`framewright plan simulate` (the paper's planning experiment) and `framewright plan next`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

SCENARIO_IDS = ("S1", "S2", "S3", "S4", "S5", "S6", "S7")


def register(sub: Any) -> None:
    """Add the `plan` command group."""
    from appliance.configfile import CONFIGS_DIR

    plan = sub.add_parser("plan", help="task planning: the scenario experiment, one plan from files")
    plan_sub = plan.add_subparsers(dest="plan_command", metavar="PLAN_COMMAND")
    plan.set_defaults(func=lambda args: (plan.print_help(), 2)[1])

    sim = plan_sub.add_parser("simulate", help="run scenarios S1-S7 (Table IV) on a design")
    sim.add_argument("--scenario", default="all", choices=(*SCENARIO_IDS, "all"))
    sim.add_argument("--runs", type=int, default=100, help="simulated assemblies per scenario")
    sim.add_argument("--seed", type=int, default=0)
    _design_and_config(sim, CONFIGS_DIR)
    sim.add_argument("--human-mix", type=float, default=None, metavar="SHARE",
                     help="Random policy: share of interventions that install (0-1; default 0.9)")
    sim.add_argument("--no-optimal", action="store_true",
                     help="skip the exact optimum (OR-Tools) column")
    sim.add_argument("--json", action="store_true", help="print the rows as one JSON document")
    sim.add_argument("--trace", type=Path, default=None, metavar="PNG",
                     help="also draw the first run of the (first) scenario as a Gantt image")
    sim.set_defaults(func=_simulate)

    opt = plan_sub.add_parser(
        "optimal", help="the minimum-makespan schedule with no intervention (OR-Tools CP-SAT)"
    )
    opt.add_argument("--team", default="homogeneous", help="team preset name or YAML file")
    _design_and_config(opt, CONFIGS_DIR)
    opt.add_argument("--time-limit", type=float, default=60.0, metavar="S",
                     help="solver time on one core; the best schedule so far and its bound after it")
    opt.add_argument("--json", action="store_true", help="print the schedule as one JSON document")
    opt.set_defaults(func=_optimal)

    nxt = plan_sub.add_parser("next", help="the plan for one state.json (no history)")
    nxt.add_argument("--design", type=Path, required=True, help="DXF or components.json")
    nxt.add_argument("--state", type=Path, required=True, help="state.json")
    nxt.add_argument("--team", default="homogeneous", help="team preset name or YAML file")
    nxt.add_argument("--person-in", action="append", default=[], metavar="ZONE",
                     help="a person is in this named zone (repeatable)")
    nxt.add_argument("--json", action="store_true")
    nxt.set_defaults(func=_next)


def _design_and_config(parser: Any, configs_dir: Path) -> None:
    parser.add_argument(
        "--design",
        type=Path,
        default=configs_dir / "designs" / "reference-frame.dxf",
        help="DXF or components.json (default: the reference frame)",
    )
    parser.add_argument("--config", type=Path, default=None,
                        help="simulation settings YAML (durations, people)")


def load_any_design(path: Path) -> Any:
    """A design from a DXF (through the importer) or a components.json."""
    from appliance.errors import BadInputError

    if not path.exists():
        raise BadInputError(path, "no such file")
    if path.suffix.lower() in (".dxf", ".btlx", ".ifc"):
        try:
            from appliance.design.importer import import_design
        except ModuleNotFoundError as exc:
            if exc.name != "appliance.design.importer":
                raise
            raise BadInputError(path, "DXF import is not available; pass a components.json") from None
        return import_design(path)
    from appliance.design.model import load_design

    return load_design(path)


def _simulate(args: argparse.Namespace) -> int:
    from appliance.configfile import validate_file
    from appliance.errors import BadInputError
    from appliance.planning.actions import ActionModel
    from appliance.sim.humans import HumanSettings
    from appliance.sim.metrics import format_moves, format_table
    from appliance.sim.scenarios import SCENARIOS, SimulationSettings, run_scenario

    if not 1 <= args.runs <= 100_000:
        raise BadInputError("--runs", f"must be between 1 and 100000, got {args.runs}")
    settings = validate_file(SimulationSettings, args.config) if args.config else SimulationSettings()
    if args.human_mix is not None:
        if not 0.0 <= args.human_mix <= 1.0:
            raise BadInputError("--human-mix", f"must be a share between 0 and 1, got {args.human_mix}")
        random_people = settings.humans.get("random", HumanSettings())
        settings.humans["random"] = random_people.model_copy(update={"install_share": args.human_mix})
    design = load_any_design(args.design)
    ids = list(SCENARIOS) if args.scenario == "all" else [args.scenario]
    optima, note = ({}, "optimum not computed (--no-optimal)") if args.no_optimal else _optima(
        design, {SCENARIOS[s].team for s in ids}, ActionModel(settings.durations))
    rows = [run_scenario(design, sid, args.runs, args.seed, settings,
                         optimum=optima.get(SCENARIOS[sid].team))[0] for sid in ids]
    if args.trace is not None:
        _write_trace(design, ids[0], args.seed, settings, args.trace)
    model = ActionModel(settings.durations)
    policies = sorted({SCENARIOS[s].policy for s in ids})
    people = [settings.humans.get(p, HumanSettings()).describe(p) for p in policies]
    if args.json:
        doc = {
            "design": design.frame_id,
            "runs": args.runs,
            "seed": args.seed,
            "action_model_cycles": settings.durations.model_dump(),
            "action_model": model.summary(),
            "humans": {p: settings.humans.get(p, HumanSettings()).model_dump() for p in policies},
            "optimum_cycles": optima,
            "rows": [r.to_json() for r in rows],
        }
        print(json.dumps(doc, indent=1))
        return 0
    print(f"design: {design.frame_id}  runs: {args.runs}  seed: {args.seed}  (mean ± sample std "
          f"over runs; xOpt = cycles / exact optimum of the team with no intervention)")
    print(format_table(rows), end="")
    print("Moved busy: tasks per run given to another coalition while robots worked on them; "
          "Cost each: robot-cycles each one lost (work done + recovery)")
    for line in filter(None, map(format_moves, rows)):
        print(line)
    print(model.summary())
    for line in people:
        print(f"people, {line}")
    if note:
        print(note)
    return 0


def _optima(design: Any, teams: set[str], model: Any) -> tuple[dict[str, int], str]:
    """The exact optimum per team, or why there is none."""
    from appliance.planning.optimal import OptimalError, optimal_schedule
    from appliance.planning.settings import load_team

    out: dict[str, int] = {}
    notes = []
    for name in sorted(teams):
        try:
            schedule = optimal_schedule(design, load_team(name), model, time_limit_s=60)
        except OptimalError as exc:
            return out, f"optimum not computed: {exc}"
        out[name] = schedule.cycles
        if not schedule.optimal:
            notes.append(f"{name}: best found {schedule.cycles}, not proved (bound {schedule.lower_bound})")
    return out, "; ".join(notes)


def _optimal(args: argparse.Namespace) -> int:
    from appliance.configfile import validate_file
    from appliance.errors import BadInputError
    from appliance.planning.actions import ActionModel
    from appliance.planning.optimal import optimal_schedule
    from appliance.planning.settings import load_team
    from appliance.sim.scenarios import SimulationSettings

    if not 0.1 <= args.time_limit <= 86_400:
        raise BadInputError("--time-limit", f"must be between 0.1 and 86400 s, got {args.time_limit}")
    settings = validate_file(SimulationSettings, args.config) if args.config else SimulationSettings()
    design = load_any_design(args.design)
    team = load_team(args.team)
    schedule = optimal_schedule(design, team, ActionModel(settings.durations), args.time_limit)
    if args.json:
        print(json.dumps({"design": design.frame_id, **schedule.to_json()}, indent=1))
        return 0
    proof = "optimal" if schedule.optimal else f"best found, lower bound {schedule.lower_bound}"
    print(f"design: {design.frame_id}  team: {team.name}  {schedule.cycles} cycles ({proof}, "
          f"{schedule.solve_s:.1f} s)")
    doc = schedule.to_json()
    for robot, tasks in doc["robots"].items():
        print(f"  {robot}: {' -> '.join(tasks)}")
    return 0


def _write_trace(design: Any, sid: str, seed: int, settings: Any, path: Path) -> None:
    """Draw one recorded run as a Gantt image (robots x cycles)."""
    import random

    import cv2

    from appliance.design.model import TYPE_COLORS
    from appliance.errors import BadInputError
    from appliance.execution.show import render_trace
    from appliance.planning.settings import load_team
    from appliance.sim.humans import HumanSettings, make_policy
    from appliance.sim.scenarios import SCENARIOS
    from appliance.sim.taskloop import run_episode

    scenario = SCENARIOS[sid]
    run_seed = seed * 1_000_003
    policy = make_policy(
        scenario.policy, settings.humans.get(scenario.policy, HumanSettings()), random.Random(run_seed)
    )
    result = run_episode(design, load_team(scenario.team), policy, scenario.method,
                         settings.durations, settings.failure_rate, run_seed, settings.max_cycles,
                         record=True)
    types = {c.component_id: c.type for c in design.components}
    img = render_trace(result.trace, types, TYPE_COLORS, result.replan_cycles)
    if not cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise BadInputError(path, "cannot write the trace image")


def _next(args: argparse.Namespace) -> int:
    from appliance.errors import BadInputError
    from appliance.planning.planner import Planner
    from appliance.planning.settings import load_team

    design = load_any_design(args.design)
    try:
        state = json.loads(args.state.read_text(encoding="utf-8"))
        installed = set(state["installed"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise BadInputError(args.state, f"not a readable state.json: {exc}") from None
    unknown = installed - set(design.ids())
    if unknown:
        raise BadInputError(args.state, f"unknown component ids {sorted(unknown)[:3]}")
    team = load_team(args.team)
    planner = Planner(design, team)
    try:
        plan = planner.update(installed, occupancy=args.person_in)
    except KeyError as exc:
        raise BadInputError("--person-in", str(exc)) from None
    if args.json:
        print(json.dumps(plan.to_json(), indent=1))
        return 0
    for item in plan.to_json()["assignments"]:
        print(f"{item['order']:>4}  {item['component_id']:<32} {' + '.join(item['robots'])}")
    for cid, reason in sorted(plan.infeasible.items()):
        print(f"   -  {cid:<32} infeasible: {reason}")
    return 0
