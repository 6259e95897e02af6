"""A co-simulation system: named FMU instances, their parameters and the connections between them.

    system = System(
        components={"ref": Component(fmus / "PeriodicReference.fmu"),
                    "ctrl": Component(fmus / "RepetitiveController.fmu", {"c2": 1000.0}),
                    "plant": Component(fmus / "TwoMassPlant.fmu")},
        connections=[("ref.r", "ctrl.r"), ("plant.x1", "ctrl.y"), ("ctrl.u", "plant.u")])
    system = System(..., interfaces={"ctrl": {"r": "ref.r", "y": "plant.x1", "x1": "plant.x1", ...}})
    system = system.replace("ctrl", Component(fmus / "LQController.fmu"))   # wired by its inputs

``evaluation_order`` turns the declared output dependencies of the FMUs into the order in which
outputs are read at one instant, and refuses algebraic loops.

Archives (FMUs, and the SSP archives of ``cosim.ssp``) are read through ``checked_archive`` and
unpacked with ``unpack``: every member's declared size is checked against ``ArchiveLimits``
before a byte is decompressed, and no member is written outside its target folder.
"""
from __future__ import annotations

import math
import os
import posixpath
import shutil
import zipfile
from dataclasses import dataclass, field, replace as dataclass_replace
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Mapping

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
class LinearTransformation:
    """What a connection carries into its input: ``factor * source + offset`` (SSP 1.0's
    LinearTransformation), for example 1000 from an output in m to an input in mm."""

    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class System:
    """Components by instance name and connections ``("src.output", "dst.input")``; step in s.

    transformations: input ``"dst.input"`` -> the LinearTransformation its connection applies
        (inputs not listed receive their source's value unchanged).
    start_time, stop_time: the experiment's own duration (s), used by ``simulate`` and written
        into an SSP archive's DefaultExperiment; stop_time None: the caller gives it.
    interfaces: component name -> the signals the loop offers whatever FMU fills that place,
        by input name (see ``replace``); the master does not read it.
    """

    components: Mapping[str, Component]
    connections: tuple[tuple[str, str], ...] | list[tuple[str, str]]
    step: float = 1e-3
    transformations: Mapping[str, LinearTransformation] = field(default_factory=dict)
    start_time: float = 0.0
    stop_time: float | None = None
    interfaces: Mapping[str, Mapping[str, str]] = field(default_factory=dict)

    def replace(self, name: str, component: Component, connections=None) -> "System":
        """The same system with the component ``name`` run by ``component`` instead.

        connections None: the new FMU is wired by its variables' names. Each of its inputs is
        fed from what the loop offers that place: the source of the replaced component's input of
        that name, or an entry of ``interfaces[name]`` (input name -> ``"component.output"``),
        so a controller of the same loop drops in with no connections given. An input the loop
        offers nothing for may stay unconnected only where the replaced FMU had it unconnected
        too; every output the loop reads from ``name`` must exist. Anything else is a
        WiringError listing what the new FMU lacks and what the loop offers.
        connections given: the system's new connections, as they are.
        """
        if name not in self.components:
            raise WiringError(f"no component named {name!r}; components: {sorted(self.components)}")
        components = {**self.components, name: component}
        if connections is None:
            try:
                connections = self._rewired(name, component)
            except ArchiveError:
                # a file that is no FMU cannot be wired: simulate names it, as for any component
                connections = self.connections
        return dataclass_replace(self, components=components, connections=connections)

    def _rewired(self, name: str, component: Component) -> list[tuple[str, str]]:
        """The connections with those into ``name`` made for the inputs of ``component``'s FMU."""
        prefix = f"{name}."
        old_fmu = self.components[name].fmu
        old_inputs = {v.name for v in model_description(old_fmu).modelVariables if v.causality == "input"}
        offered = {dst[len(prefix):]: src for src, dst in self.connections if dst.startswith(prefix)}
        offered.update(self.interfaces.get(name, {}))
        variables = model_description(component.fmu).modelVariables
        inputs = [v.name for v in variables if v.causality == "input"]
        outputs = {v.name for v in variables if v.causality == "output"}
        lacking = [i for i in inputs if i not in offered and i not in old_inputs]
        read = [(src, dst) for src, dst in self.connections
                if src.startswith(prefix) and src[len(prefix):] not in outputs]
        if lacking or read:
            offers = ", ".join(f"{i} <- {src}" for i, src in offered.items()) or "nothing"
            problems = []
            if lacking:
                problems.append(f"its inputs {', '.join(lacking)} have no source in this loop "
                                f"(it offers {name}: {offers})")
            if read:
                problems.append("the loop reads " + ", ".join(f"{src} (into {dst})" for src, dst in read)
                                + f", which it does not output (its outputs: {', '.join(sorted(outputs))})")
            raise WiringError(f"{Path(component.fmu).name} cannot replace {name} "
                              f"({Path(old_fmu).name}): {'; '.join(problems)}; pass connections=[...] "
                              f"to wire it yourself")
        wanted = {i: offered[i] for i in inputs if i in offered}
        kept = []
        for src, dst in self.connections:
            if not dst.startswith(prefix):
                kept.append((src, dst))
            elif wanted.get(dst[len(prefix):]) == src:  # unchanged: kept in its place
                kept.append((src, dst))
                del wanted[dst[len(prefix):]]
        return kept + [(src, f"{prefix}{i}") for i, src in wanted.items()]


class ArchiveError(WiringError):
    """A ZIP archive (FMU or SSP) that is not one, or exceeds ``ArchiveLimits``."""


@dataclass(frozen=True)
class ArchiveLimits:
    """What an archive may hold before anything is unpacked. Our own FMUs are about 0.4 MB
    (5 MB for a loop FMU) unpacked, 20-90 members, compressed 1:1 to 1:12; these limits leave
    a wide margin and stop a zip bomb (a 1.4 MB member inflating to 1 GiB) before it inflates."""

    #: sum of the uncompressed sizes of the members unpacked from one archive
    total_bytes: int = 256 * 2**20
    #: uncompressed : compressed size of a member larger than ``ratio_above_bytes``
    ratio: float = 100.0
    ratio_above_bytes: int = 2**20
    members: int = 10_000


LIMITS = ArchiveLimits()


def checked_archive(path: Path, what: str, limits: ArchiveLimits = LIMITS) -> zipfile.ZipFile:
    """``path`` opened as a ZIP file whose directory is sane: at most ``limits.members`` members,
    every member name a relative path inside the archive. ``what`` names the file in errors
    (e.g. ``"FMU file x.fmu"`` or ``"a.ssp: member resources/x.fmu"``)."""
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as error:
        raise ArchiveError(f"{what} is not a ZIP archive ({error})") from None
    infos = archive.infolist()
    if len(infos) > limits.members:
        archive.close()
        raise ArchiveError(f"{what} has {len(infos)} members; allowed: at most {limits.members}")
    seen = set()
    for info in infos:
        if inside_archive(info.filename) is None:
            archive.close()
            raise ArchiveError(f"{what}: member name {info.filename!r} points outside the archive")
        if info.filename in seen:  # tools differ in which of the two they read
            archive.close()
            raise ArchiveError(f"{what}: member name {info.filename!r} occurs twice")
        seen.add(info.filename)
    return archive


def inside_archive(name: str) -> str | None:
    """The normalised form of a member name or relative reference, or None where it is absolute,
    climbs out with ``..``, uses backslashes or a drive or URI scheme, or is empty."""
    if not name or "\\" in name or "\0" in name or name.startswith("/") or ":" in name.split("/")[0]:
        return None
    normal = posixpath.normpath(name)
    if normal in (".", "..") or normal.startswith("../"):
        return None
    return normal


def check_sizes(archive: zipfile.ZipFile, names: Iterable[str], what: str,
                limits: ArchiveLimits = LIMITS) -> None:
    """Refuse, before decompressing, members whose declared sizes exceed ``limits``. The declared
    size is what zipfile inflates at most (a member that inflates past it fails its CRC)."""
    total = 0
    for name in names:
        info = archive.getinfo(name)
        total += info.file_size
        ratio = info.file_size / max(info.compress_size, 1)
        if info.file_size > limits.ratio_above_bytes and ratio > limits.ratio:
            raise ArchiveError(f"{what}: member {name!r} inflates {ratio:.0f}:1 to {info.file_size} "
                               f"bytes; allowed: at most {limits.ratio:g}:1 for members over "
                               f"{limits.ratio_above_bytes} bytes")
        if total > limits.total_bytes:
            raise ArchiveError(f"{what}: members unpack to more than {limits.total_bytes} bytes "
                               f"(at {name!r}); allowed: at most {limits.total_bytes} bytes")


def read_member(archive: zipfile.ZipFile, name: str, what: str) -> bytes:
    """One member's bytes (sizes checked first); a corrupt member is an ArchiveError naming it."""
    check_sizes(archive, [name], what)
    try:
        return archive.read(name)
    except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError, RuntimeError) as error:
        raise ArchiveError(f"{what}: member {name!r} cannot be read ({error})") from None


def unpack(path: Path, target: Path, what: str, names: Iterable[str] | None = None) -> Path:
    """Unpack the members ``names`` (default: all) of the archive ``path`` into ``target``, a
    folder that must not exist yet (made here, private to this user), after ``check_sizes``."""
    with checked_archive(path, what) as archive:
        names = [info.filename for info in archive.infolist()] if names is None else list(names)
        check_sizes(archive, names, what)
        os.makedirs(target, mode=0o700)
        try:
            for name in names:
                destination = target / inside_archive(name)
                if name.endswith("/"):
                    destination.mkdir(parents=True, exist_ok=True)
                    continue
                destination.parent.mkdir(parents=True, exist_ok=True)
                with archive.open(name) as source, open(destination, "xb") as sink:
                    shutil.copyfileobj(source, sink)
        except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError, RuntimeError) as error:
            shutil.rmtree(target, ignore_errors=True)
            raise ArchiveError(f"{what}: member {name!r} cannot be unpacked ({error})") from None
    return target


@lru_cache(maxsize=64)
def _model_description(path: Path, mtime: float):
    what = f"FMU file {path}"
    with checked_archive(path, what) as archive:
        if "modelDescription.xml" not in archive.namelist():
            raise ArchiveError(f"{what} has no modelDescription.xml: not an FMU")
        read_member(archive, "modelDescription.xml", what)  # sizes and CRC checked before fmpy reads it
    try:
        return read_model_description(str(path))
    except Exception as error:  # fmpy raises a bare Exception for a schema violation
        raise WiringError(f"{what}: its modelDescription.xml is not valid FMI 2.0: "
                          f"{str(error).splitlines()[0] if str(error) else type(error).__name__}") from None


def _missing_fmu(path: Path) -> str:
    """What to say of an FMU file that is not there: one of the package's FMUs wants building
    (or another name); a file of the user's own is only named."""
    from . import fmu_folder

    try:
        package_folder = fmu_folder.fmu_dir().resolve()
    except fmu_folder.FmuFolderError as error:
        return f"FMU file {path} does not exist ({error})"
    if path.resolve().parent != package_folder:
        return f"FMU file {path} does not exist (looked at {path.resolve()})"
    available = fmu_folder.available_fmus()
    if not available:
        return f"FMU file {path} does not exist: {fmu_folder.missing_fmus_message()}"
    return f"FMU file {path} does not exist; the FMUs in {package_folder}: {', '.join(available)}"


def model_description(path: Path):
    """The parsed modelDescription of an FMU file (cached while the file is unchanged)."""
    path = Path(path)
    if not path.is_file():
        raise WiringError(_missing_fmu(path))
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
    for port, transformation in system.transformations.items():
        if not any(str(dst) == port for dst in sources):
            raise WiringError(f"transformation on {port!r}: no connection ends there; connected "
                              f"inputs: {', '.join(str(dst) for dst in sources) or 'none'}")
        if not (math.isfinite(transformation.factor) and math.isfinite(transformation.offset)):
            raise WiringError(f"transformation on {port}: factor {transformation.factor!r} and "
                              f"offset {transformation.offset!r} must be finite")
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
