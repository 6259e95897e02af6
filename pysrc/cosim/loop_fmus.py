"""The papers' main closed loops as single FMUs, so that the fmpy command line runs them:

    fmpy simulate fmus/RepetitiveLoop.fmu --show-plot     # paper 000, Fig. 4
    fmpy simulate fmus/ShapedPIDLoop.fmu --show-plot      # paper 001, Fig. 12
    fmpy simulate fmus/ContourLoop.fmu --show-plot        # paper 002, Fig. 6

Each is fmpy's container FMU (``fmpy.container_fmu``) holding the package's own FMUs, wired and
parameterised as the Systems of ``loops``, ``loops_pid`` and ``loops_contour``; the parameter
values a System sets become parameters of the container (``ctrl.Kp``, ``plant.m1``, ...), so
``fmpy simulate fmus/ShapedPIDLoop.fmu --start-values ctrl.Kp 5`` changes them.

How the container runs its components (fmpy 0.3.32, container 0.1.0; measured in
tests/test_loop_fmus.py, the parallelDoStep abort by hand): at every fixed internal step (1 ms)
it steps all components one after the other, then walks the connections in the order they are
listed, each one a get from the source and a set on the destination; once more so in
initialization mode. Its ``parallelDoStep`` is not implemented for FMI 2 components: fmi2DoStep
panics ("not yet implemented") and aborts the process, so it stays off. The package's
controllers compute a feedthrough output when it is read, from the inputs set just before, so
connections listed in our master's ``evaluation_order`` make the container the same
sample-for-sample loop as ``simulate(..., algorithm="ordered")``: no delay. Listed the other way
round, every feedthrough output is read before its inputs are updated, and the plants follow
``algorithm="jacobi"``.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import attrs
import fmpy
from fmpy import read_model_description
from fmpy.container_fmu import __version__ as CONTAINER_VERSION
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.container_fmu.config import Component as ContainerComponent
from fmpy.container_fmu.config import Configuration, Connection
from fmpy.model_description import (CoSimulation, DefaultExperiment, ModelDescription,
                                    ModelVariable, Unknown)

from .system import Component, Port, System, evaluation_order, resolved_connections

PACKAGE = Path(__file__).resolve().parent
HASHES_FILE = ".loop-hashes.json"


@dataclass(frozen=True)
class LoopFMU:
    """One loop FMU: its file stem, a one-line description, the System it packs (a function,
    so the design it needs is computed only when the FMU is built), the outputs it exposes
    (output name -> ``component.variable``) and its DefaultExperiment stop time (s).

    fmpy's CLI records every DefaultExperiment stepSize (1 ms), doubled until at most 1000
    samples, and stops at the last whole interval: each stop time is a whole number of those
    intervals (8 ms for 6 and 6.4 s, 128 ms for 80 s) so the run ends at the stop time.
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
    from .loops_pid import pid_gains, shaped_pid_loop
    return shaped_pid_loop(pid_gains(benchmark_design()))


def _contour_loop() -> System:
    from .loops_contour import ccc_loop
    return ccc_loop({}, path="polygon")


LOOPS: tuple[LoopFMU, ...] = (
    LoopFMU("RepetitiveLoop",
            "Paper 000, Fig. 4: periodic reference -> repetitive controller -> two-mass plant, "
            "x1 fed back; three periods of L = 2 s",
            _repetitive_loop, {"r": "ref.r", "x1": "plant.x1", "e": "ctrl.e"}, 6.0),
    LoopFMU("ShapedPIDLoop",
            "Paper 001, Fig. 12: shaped reference -> root-locus PID with the force profile as "
            "feedforward -> benchmark two-mass plant; the 50.5 s move and 29.5 s after it",
            _shaped_pid_loop,
            {"r": "ref.r", "x1": "plant.x1", "x2": "plant.x2", "F_ref": "ref.F_ref", "u": "ctrl.u"},
            80.0),
    LoopFMU("ContourLoop",
            "Paper 002, Fig. 6: R = 50 mm circle as a 1024-gon at 3 m/min -> cross-coupled "
            "controller (the paper's optimal gains) -> x and y axes; one revolution (6.28 s)",
            _contour_loop, {"xp": "x.p", "yp": "y.p", "eps": "ctrl.eps"}, 6.4),
)

#: file names of the loop FMUs, for tools that treat fmus/ as the single-model FMUs only
LOOP_FMU_FILES = tuple(f"{loop.name}.fmu" for loop in LOOPS)


def with_fmu_dir(system: System, fmu_dir: Path) -> System:
    """The system with every component's FMU taken from fmu_dir (same file names)."""
    components = {name: Component(Path(fmu_dir) / Path(c.fmu).name, c.parameters, c.rate)
                  for name, c in system.components.items()}
    return System(components, list(system.connections), system.step)


def ordered_connections(system: System, feedthrough_first: bool = True) -> list[tuple[Port, Port]]:
    """The connections (source, destination) in the order the container should pass them.

    feedthrough_first: sorted by the source's place in ``evaluation_order``, so every
    feedthrough output is read after the inputs it depends on were set (our ordered master);
    False lists them the other way round (every output read before its inputs are updated,
    our Jacobi master).
    """
    order = {port: i for i, port in enumerate(evaluation_order(system))}
    return sorted(((src, dst) for dst, src in resolved_connections(system).items()),
                  key=lambda pair: order[pair[0]], reverse=not feedthrough_first)


def _scalar(variable: ModelVariable, name: str, causality: str, start=None) -> ModelVariable:
    """A container variable that mirrors a component variable (type, unit, description)."""
    return ModelVariable(name=name, type=variable.type, causality=causality,
                         variability="fixed" if causality == "parameter" else variable.variability,
                         initial="exact" if causality == "parameter" else None,
                         description=variable.description, unit=variable.unit,
                         start=None if start is None else _literal(start))


def _float64(variable: ModelVariable) -> ModelVariable:
    """The variable as the container's configuration must name its type: fmpy 0.3.32 writes a
    connection's type as the component declares it, and the container reads "Real" (FMI 2)
    as an unknown type; only Real variables are connected (``resolved_connections``)."""
    return attrs.evolve(variable, type="Float64")


def _literal(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def configuration(loop: LoopFMU, fmu_dir: Path, feedthrough_first: bool = True) -> Configuration:
    """fmpy's container configuration for one loop over the FMUs in fmu_dir; feedthrough_first
    as ``ordered_connections``."""
    system = with_fmu_dir(loop.system(), fmu_dir)
    descriptions = {name: read_model_description(str(c.fmu)) for name, c in system.components.items()}
    variables = {name: {v.name: v for v in d.modelVariables} for name, d in descriptions.items()}
    components = {name: ContainerComponent(name=name, filename=Path(c.fmu),
                                           modelDescription=descriptions[name])
                  for name, c in system.components.items()}

    # the container answers value reference 0 with its time: the first variable
    model_variables = [ModelVariable(name="time", type="Real", causality="independent",
                                     variability="continuous", description="Simulation time")]
    mappings = {}
    outputs = []
    for output, source in loop.outputs.items():
        component, _, name = source.partition(".")
        variable = _scalar(variables[component][name], output, "output")
        model_variables.append(variable)
        mappings[variable] = [(components[component], variables[component][name])]
        outputs.append(variable)
    for component, c in system.components.items():
        for name, value in c.parameters.items():
            variable = _scalar(variables[component][name], f"{component}.{name}", "parameter", value)
            model_variables.append(variable)
            mappings[variable] = [(components[component], variables[component][name])]

    units = {}
    for description in descriptions.values():
        for unit in description.unitDefinitions:
            units.setdefault(unit.name, unit)
    used = {v.unit for v in model_variables if v.unit}
    connections = [Connection(components[src.component], [_float64(variables[src.component][src.variable])],
                              components[dst.component], [_float64(variables[dst.component][dst.variable])])
                   for src, dst in ordered_connections(system, feedthrough_first)]
    description = ModelDescription(
        fmiVersion="2.0", modelName=loop.name, description=loop.description,
        instantiationToken="{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"servo-fmu/{loop.name}")) + "}",
        generationTool=f"servo-fmu cosim.loop_fmus (fmpy {fmpy.__version__} container FMU)",
        unitDefinitions=[units[name] for name in sorted(used)],
        defaultExperiment=DefaultExperiment(startTime="0.0", stopTime=repr(loop.stop_time),
                                            stepSize=repr(system.step)),
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=system.step,
                                  needsExecutionTool=True),
        modelVariables=model_variables,
        outputs=[Unknown(variable=v, dependencies=[]) for v in outputs],  # the loop has no inputs
        initialUnknowns=[Unknown(variable=v) for v in outputs])
    return Configuration(parallelDoStep=False, modelDescription=description,
                         components=list(components.values()), connections=connections,
                         variableMappings=mappings)


def build_loop_fmu(loop: LoopFMU, fmu_dir: Path, output: Path, feedthrough_first: bool = True) -> Path:
    """Write the container FMU of one loop to output; feedthrough_first as ``ordered_connections``."""
    config = configuration(loop, fmu_dir, feedthrough_first)
    with tempfile.TemporaryDirectory(prefix="loop_fmu_") as work:
        unzipdir = Path(work) / "container"
        unzipdir.mkdir()
        staged = Path(work) / "Container.fmu"
        create_container_fmu(config, unzipdir, staged)
        shutil.move(str(staged), str(output))
    return output


def _input_hash(fmu_dir: Path) -> str:
    """Everything the loop FMUs are made of: the single FMUs, the package's source (the loop
    wiring, parameters and designs) and the fmpy container version."""
    digest = hashlib.sha256(f"fmpy {fmpy.__version__}, container {CONTAINER_VERSION}".encode())
    for source in sorted(PACKAGE.rglob("*.py")):
        digest.update(source.relative_to(PACKAGE).as_posix().encode())
        digest.update(source.read_bytes())
    for fmu in sorted(Path(fmu_dir).glob("*.fmu")):
        if fmu.name not in LOOP_FMU_FILES:
            digest.update(fmu.name.encode())
            digest.update(fmu.read_bytes())
    return digest.hexdigest()


def build_loop_fmus(fmu_dir: Path) -> list[Path]:
    """Build fmu_dir/<Loop>.fmu for every loop of LOOPS from the single FMUs in fmu_dir.

    A loop FMU is rebuilt only when the hash of its inputs (recorded in fmu_dir/.loop-hashes.json)
    changed, so calling this again after ``build.py`` is cheap. Returns the loop FMU paths.
    """
    fmu_dir = Path(fmu_dir)
    record = fmu_dir / HASHES_FILE
    hashes = json.loads(record.read_text()) if record.exists() else {}
    digest = _input_hash(fmu_dir)
    built = []
    for loop in LOOPS:
        target = fmu_dir / f"{loop.name}.fmu"
        if not target.exists() or hashes.get(loop.name) != digest:
            print(f"building {target}")
            build_loop_fmu(loop, fmu_dir, target)
            hashes[loop.name] = digest
            record.write_text(json.dumps(hashes, indent=2, sort_keys=True) + "\n")
        built.append(target)
    return built
