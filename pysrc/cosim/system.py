"""A co-simulation system: named FMU instances, their parameters and the connections between them.

    system = System(
        components={"ref": Component(fmus / "PeriodicReference.fmu"),
                    "ctrl": Component(fmus / "RepetitiveController.fmu", {"c2": 1000.0}),
                    "plant": Component(fmus / "TwoMassPlant.fmu")},
        connections=[("ref.r", "ctrl.r"), ("plant.x1", "ctrl.y"), ("ctrl.u", "plant.u")])
    system = system.replace("ctrl", Component(fmus / "LQController.fmu"), connections=[...])

``evaluation_order`` turns the declared output dependencies of the FMUs into the order in which
outputs are read at one instant, and refuses algebraic loops.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace as dataclass_replace
from functools import lru_cache
from pathlib import Path
from typing import Mapping

from fmpy import read_model_description


class WiringError(ValueError):
    """A system that cannot be simulated: unknown variable, bad connection, algebraic loop."""


@dataclass(frozen=True)
class Component:
    """One FMU instance: the FMU file, the parameter values that differ from its start values,
    and its rate: it is sampled every ``rate``-th communication point (1: every point)."""

    fmu: Path
    parameters: Mapping[str, float | int | bool] = field(default_factory=dict)
    rate: int = 1

    def with_parameters(self, **values) -> "Component":
        return Component(self.fmu, {**self.parameters, **values}, self.rate)


@dataclass(frozen=True)
class System:
    """Components by instance name and connections ``("src.output", "dst.input")``; step in s."""

    components: Mapping[str, Component]
    connections: tuple[tuple[str, str], ...] | list[tuple[str, str]]
    step: float = 1e-3

    def replace(self, name: str, component: Component, connections=None) -> "System":
        """The same system with one component swapped (and, optionally, new connections)."""
        if name not in self.components:
            raise WiringError(f"no component named {name!r}; components: {sorted(self.components)}")
        components = {**self.components, name: component}
        return dataclass_replace(self, components=components,
                                 connections=self.connections if connections is None else connections)


@lru_cache(maxsize=64)
def _model_description(path: Path, mtime: float):
    return read_model_description(str(path))


def model_description(path: Path):
    """The parsed modelDescription of an FMU file (cached while the file is unchanged)."""
    path = Path(path)
    if not path.is_file():
        raise WiringError(f"FMU file {path} does not exist (run `python build.py` to build the FMUs)")
    return _model_description(path.resolve(), path.stat().st_mtime)


@dataclass(frozen=True)
class Port:
    component: str
    variable: str

    def __str__(self) -> str:
        return f"{self.component}.{self.variable}"


def parse_port(text: str, system: System) -> tuple[Port, object]:
    """The port named ``component.variable`` and its fmpy ModelVariable."""
    component, _, variable = text.partition(".")
    if not variable:
        raise WiringError(f"connection end {text!r} is not of the form component.variable")
    if component not in system.components:
        raise WiringError(f"connection end {text!r}: no component {component!r}; "
                           f"components: {sorted(system.components)}")
    variables = {v.name: v for v in model_description(system.components[component].fmu).modelVariables}
    if variable not in variables:
        raise WiringError(f"connection end {text!r}: {component} has no variable {variable!r}; "
                           f"its variables: {', '.join(variables)}")
    return Port(component, variable), variables[variable]


def resolved_connections(system: System) -> dict[Port, Port]:
    """Destination input -> source output, checked: outputs feed inputs, Real only, one source."""
    sources: dict[Port, Port] = {}
    for src_text, dst_text in system.connections:
        src, src_var = parse_port(src_text, system)
        dst, dst_var = parse_port(dst_text, system)
        if src_var.causality != "output":
            raise WiringError(f"connection {src} -> {dst}: {src} is a {src_var.causality}, not an output")
        if dst_var.causality != "input":
            raise WiringError(f"connection {src} -> {dst}: {dst} is a {dst_var.causality}, not an input")
        if src_var.type != "Real" or dst_var.type != "Real":
            raise WiringError(f"connection {src} -> {dst}: only Real variables can be connected")
        if dst in sources:
            raise WiringError(f"input {dst} is connected twice: from {sources[dst]} and from {src}")
        sources[dst] = src
    return sources


def output_dependencies(system: System) -> dict[Port, list[Port]]:
    """Every output of every component -> the inputs of its component it depends on now."""
    dependencies: dict[Port, list[Port]] = {}
    for name, component in system.components.items():
        description = model_description(component.fmu)
        for unknown in description.outputs:
            declared = unknown.dependencies
            inputs = ([v for v in description.modelVariables if v.causality == "input"]
                      if declared is None else declared)
            dependencies[Port(name, unknown.variable.name)] = [Port(name, v.name) for v in inputs]
    return dependencies


def evaluation_order(system: System) -> list[Port]:
    """Outputs in an order where each is read after the outputs that feed it through inputs.

    Raises WiringError naming the components and variables of an algebraic loop.
    """
    sources = resolved_connections(system)
    dependencies = output_dependencies(system)
    order: list[Port] = []
    state: dict[Port, str] = {}

    def visit(output: Port, path: list[Port]) -> None:
        if state.get(output) == "done":
            return
        if state.get(output) == "visiting":
            cycle = (path[path.index(output):] + [output])[::-1]  # in signal-flow order
            raise WiringError("algebraic loop (a cycle of direct feedthrough): "
                               + " -> ".join(str(port) for port in cycle))
        state[output] = "visiting"
        for port in dependencies[output]:
            if port in sources:
                visit(sources[port], path + [output, port])
        state[output] = "done"
        order.append(output)

    for output in dependencies:
        visit(output, [])
    return order
