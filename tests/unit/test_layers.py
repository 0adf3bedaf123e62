"""The import graph (grimp): no import circles, and layers that point one way.

From the bottom up: the base (errors, configuration files, workcell) -> design -> camera and
the synthetic workcell -> perception -> agents -> state -> planning -> execution -> the
paper's planning experiment -> the service and the box around it (updates, fleet, provision,
labelling, the whole site configuration). A module may import its own layer and the layers
below it, never one above. Each subsystem's `commands.py` and `appliance/cli.py` are the
command line, on top of everything (with the desk tools they run): nothing else imports them. Drivers implement their
subsystem's interface and are chosen by name and imported late (style.md 1), so nothing but
the command line imports `drivers` directly.
"""

from __future__ import annotations

import graphlib
from functools import cache

import grimp
import pytest
from grimp import Layer

PACKAGES = ("appliance", "drivers")
#: high to low; a Layer groups siblings that may import each other
LAYERS = (
    Layer("appliance.service", "appliance.updates", "appliance.fleet", "appliance.provision",
          "appliance.label", "appliance.config", independent=False),
    Layer("appliance.sim.scenarios", "appliance.sim.taskloop", "appliance.sim.metrics",
          "appliance.sim.humans", independent=False),
    "appliance.execution",
    "appliance.planning",
    "appliance.state",
    "appliance.agents",
    "appliance.perception",
    Layer("appliance.camera", "appliance.sim.render", "appliance.sim.scene", "appliance.sim.dataset",
          "appliance.sim.buildorder", independent=False),
    "appliance.design",
    Layer("appliance.workcell", "appliance.configfile", "appliance.loading", "appliance.errors",
          independent=False),
)


@cache
def graph(with_tests: bool = False) -> grimp.ImportGraph:
    """The import graph of the product (and of the tests), TYPE_CHECKING imports included."""
    packages = PACKAGES + (("tests",) if with_tests else ())
    return grimp.build_graph(*packages, cache_dir=None)


#: desk tools run only from a command (not on the box's loop): they sit with the command line
DESK_TOOLS = ("appliance.agents.learned.train",)


def is_command_line(module: str) -> bool:
    return module in ("appliance.cli", *DESK_TOOLS) or module.endswith(".commands")


def where(importer: str, imported: str) -> str:
    lines = graph().get_import_details(importer=importer, imported=imported)
    return ", ".join(f"{importer}:{d['line_number']} {d['line_contents']}" for d in lines) or \
        f"{importer} -> {imported}"


def test_every_module_is_in_a_layer() -> None:
    """A new top-level package or module must be given its place in LAYERS."""
    named = set()
    for layer in LAYERS:
        named |= set(layer.module_tails) if isinstance(layer, Layer) else {layer}
    loose = sorted(
        m for m in graph().modules
        if m.startswith("appliance.") and not is_command_line(m) and m != "appliance.data"
        and not any(m == n or m.startswith(n + ".") for n in named)
        and not any(n.startswith(m + ".") for n in named))  # a package holding named layers
    assert not loose, f"modules in no layer (add them to LAYERS): {', '.join(loose)}"


def circle(g: grimp.ImportGraph) -> list[str]:
    """One import circle in the graph (each module imported by the next), or []."""
    deps = {m: g.find_modules_directly_imported_by(m) for m in g.modules}
    try:
        graphlib.TopologicalSorter(deps).prepare()
    except graphlib.CycleError as exc:
        return list(exc.args[1])
    return []


@pytest.mark.parametrize("with_tests", [False, True], ids=["product", "with tests"])
def test_no_import_circles(with_tests: bool) -> None:
    found = circle(graph(with_tests))
    assert not found, "import circle: " + " <- ".join(found)


def test_layers_point_one_way() -> None:
    g = grimp.build_graph(*PACKAGES, cache_dir=None)  # a copy to take the command line out of
    for module in [m for m in g.modules if is_command_line(m)]:
        g.remove_module(module)
    illegal = g.find_illegal_dependencies_for_layers(LAYERS)
    found = []
    for dep in sorted(illegal, key=lambda d: (d.importer, d.imported)):
        for route in dep.routes:
            chain = " -> ".join([*sorted(route.heads), *route.middle, *sorted(route.tails)])
            found.append(f"{dep.importer} imports {dep.imported}, above it: {chain}")
    assert not found, "imports running back up the layers:\n" + "\n".join(found)


def test_only_the_command_line_imports_commands() -> None:
    g = graph()
    wrong = [where(importer, m) for m in g.modules if is_command_line(m)
             for importer in g.find_modules_that_directly_import(m)
             if not is_command_line(importer)]
    assert not wrong, "a command module imported from below the command line: " + "; ".join(wrong)


def test_drivers_are_chosen_by_name_not_imported() -> None:
    g = graph()
    wrong = [where(m, i) for m in g.modules
             if m.startswith("appliance") and not is_command_line(m)
             for i in g.find_modules_directly_imported_by(m) if i.startswith("drivers")]
    assert not wrong, "the product imports a driver directly (choose it by name): " + "; ".join(wrong)


def test_a_circle_and_a_back_up_import_are_caught() -> None:
    """The checks themselves: a circle and an import from design up to the service."""
    g = grimp.build_graph(*PACKAGES, cache_dir=None)
    g.add_import(importer="appliance.design.model", imported="appliance.service.app")
    assert g.find_illegal_dependencies_for_layers(LAYERS)
    assert "appliance.design.model" in circle(g)  # the service imports the design model
