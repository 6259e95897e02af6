"""The papers' main closed loops as single FMUs, for the fmpy command line and for other tools:

    fmpy simulate fmus/RepetitiveLoop.fmu --output-file rc.csv     # paper 000, Fig. 4 (10 periods)
    fmpy simulate fmus/ShapedPIDLoop.fmu --output-file pid.csv     # paper 001, Fig. 12
    fmpy simulate fmus/ContourLoop.fmu --output-file ccc.csv       # paper 002, the circle

Each is a model of its own (models/closed_loop.py) over the package's FMI layer, like every single
FMU: it runs the component models of the System it packs (``loops``, ``loops.shaped_pid``,
``loops.contour``) with the ordered master's schedule compiled in, so at any communication step a
host chooses it equals ``simulate(..., algorithm="ordered")`` of the separate FMUs, sample for
sample. Tools whose masters are Jacobi (most are) cannot run the separate FMUs of these loops
without a one-step delay that makes paper 000's loop diverge; the loop FMU spares them that.

They replace fmpy's container FMUs, which aborted the host on a bad resource location, hung on a
huge step, offered no FMU state and carried invalid XML; a loop FMU gets the layer's state
machine, checks and saved states like any other FMU of the package.

This module says what each loop FMU is (its System, outputs, experiment) and writes its model's
source; ``build.py`` builds it (``build_loop_fmus``). It needs no compiled part of the package, so
the build of a source tree can import it before that tree was ever installed.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .system import Component, System, evaluation_order, resolved_connections


@dataclass(frozen=True)
class LoopFMU:
    """One loop FMU: its name (the model class and file stem), a one-line description, the System
    it packs (a function, so the design it needs is computed only when the FMU is built), the
    outputs it exposes (output name -> ``component.variable``) and its DefaultExperiment stop time
    (s), the paper's figure.

    fmpy's CLI records every DefaultExperiment stepSize (1 ms), doubled until at most 1000
    samples, and stops at the last whole interval: each stop time is a whole number of those
    intervals (32 ms for 20 s, 8 ms for 6.4 s, 128 ms for 80 s) so the run ends at the stop time.
    """

    name: str
    description: str
    system: Callable[[], System]
    outputs: dict[str, str]
    stop_time: float


def _repetitive_loop() -> System:
    from .loops import two_mass_loop
    return two_mass_loop("rc")


def _shaped_pid_loop() -> System:
    from .design.pid import benchmark_design
    from .loops.shaped_pid import pid_gains, shaped_pid_loop
    return shaped_pid_loop(pid_gains(benchmark_design()))


def _contour_loop() -> System:
    from .loops.contour import ccc_loop
    return ccc_loop({}, path="polygon")


LOOPS: tuple[LoopFMU, ...] = (
    LoopFMU("RepetitiveLoop",
            "Paper 000, Fig. 4: periodic reference -> repetitive controller -> two-mass plant, "
            "x1 fed back; ten periods of L = 2 s",
            _repetitive_loop, {"r": "ref.r", "x1": "plant.x1", "e": "ctrl.e", "u": "ctrl.u"}, 20.0),
    LoopFMU("ShapedPIDLoop",
            "Paper 001, Fig. 12: shaped reference -> root-locus PID with the force profile as "
            "feedforward -> benchmark two-mass plant; the 50.5 s move and 29.5 s after it",
            _shaped_pid_loop,
            {"r": "ref.r", "x1": "plant.x1", "x2": "plant.x2", "F_ref": "ref.F_ref", "u": "ctrl.u"},
            80.0),
    LoopFMU("ContourLoop",
            "Paper 002, Fig. 6: R = 50 mm circle as a 1024-gon at 3 m/min -> cross-coupled "
            "controller (the paper's optimal gains) -> x and y axes; one revolution (6.28 s)",
            _contour_loop, {"xp": "x.p", "yp": "y.p", "eps": "ctrl.eps", "eps_exact": "ctrl.eps_exact"}, 6.4),
)

#: file names of the loop FMUs, for tools that treat fmus/ as the single-model FMUs only
LOOP_FMU_FILES = tuple(f"{loop.name}.fmu" for loop in LOOPS)


def with_fmu_dir(system: System, fmu_dir: Path) -> System:
    """The system with every component's FMU taken from fmu_dir (same file names); connections,
    transformations, step and experiment unchanged."""
    components = {name: Component(Path(fmu_dir) / Path(c.fmu).name, c.parameters, c.rate)
                  for name, c in system.components.items()}
    return dataclasses.replace(system, components=components)


def ordered_connections(system: System) -> list[tuple[str, str]]:
    """The connections ("component.output", "component.input") in the order the ordered master
    passes them: by the source's place in ``evaluation_order``, so every feedthrough output is
    read after the inputs it depends on were set."""
    order = {port: i for i, port in enumerate(evaluation_order(system))}
    pairs = sorted(((src, dst) for dst, src in resolved_connections(system).items()), key=lambda p: order[p[0]])
    return [(f"{src.component}.{src.variable}", f"{dst.component}.{dst.variable}") for src, dst in pairs]


def loop_module(loop: LoopFMU, scripts: dict[str, Path], fmu_dir: Path | None = None) -> str:
    """The Python source of the loop's model: a ClosedLoop subclass with its System compiled in.
    scripts: model class name -> its file in models/ (the component FMUs' models).
    fmu_dir: the folder of the component FMUs whose declared dependencies order the connections
    (default: where the loop's System takes them from)."""
    system = loop.system() if fmu_dir is None else with_fmu_dir(loop.system(), fmu_dir)
    if system.transformations:
        # the loop passes every connection's value unchanged (ClosedLoop, closed_loop.c)
        raise ValueError(f"loop {loop.name}: its system transforms {', '.join(sorted(system.transformations))}; "
                         "loop FMUs pass connections unchanged, so a system with transformations "
                         "cannot be packed into one")
    classes = {}
    for name, component in system.components.items():
        if component.rate != 1:
            raise ValueError(f"loop {loop.name}: component {name} runs every {component.rate} steps; "
                             "loop FMUs run every component at the internal step")
        classes[name] = Path(component.fmu).stem
        if classes[name] not in scripts:
            raise ValueError(f"loop {loop.name}: component {name} is {classes[name]}, not a model of models/")
    imports = sorted({(scripts[cls].stem, cls) for cls in classes.values()})
    parameters = {name: dict(c.parameters) for name, c in system.components.items() if c.parameters}
    return "\n".join([
        f'"""{loop.name}: {loop.description}. Written by cosim.loop_fmus: do not edit."""',
        "from closed_loop import ClosedLoop, loop_variables",
        "from fmu_glue import experiment",
        *(f"from {module} import {cls}" for module, cls in imports),
        "",
        "",
        f"class {loop.name}(ClosedLoop):",
        f"    description = {loop.description!r}",
        f"    default_experiment = experiment(stop_time={loop.stop_time!r})",
        f"    components = {{{', '.join(f'{n!r}: {c}' for n, c in classes.items())}}}",
        f"    connections = {tuple(ordered_connections(system))!r}",
        f"    outputs = {loop.outputs!r}",
        f"    internal_step = {system.step!r}",
        f"    variables = loop_variables(components, {parameters!r}, outputs)",
        "",
    ])
