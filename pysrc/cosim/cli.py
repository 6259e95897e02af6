"""The ``cosim`` command.

    cosim run rc [--controller lq] [--out DIR]     paper 000 (or its loop with another controller)
    cosim run rc --set plant.m1=3 [--set ...]      the same with a parameter changed in every run
    cosim run all [--out DIR] [--jobs N]           every experiment, each in DIR/<name>/, in parallel
    cosim list                                     the experiments, controllers and loops
    cosim show rc                                  a loop's FMUs, parameters and wiring, for a tool
    cosim sweep rc --samples 200 [--scheduler ADDR] Monte Carlo over the paper's uncertainty (dask)
    cosim export-ssp ccc-circle loop.ssp           a paper's loop as an SSP archive for other tools
    cosim export-fmus DIR [--flavour native]       the FMUs, copied for a tool, with their platforms
    cosim fmu-path [TwoMassPlant]                  where the FMUs are (see cosim.fmu_folder)
    cosim example-path [voltage_step.csv]          where the README's example input files are
    cosim plot result.csv result.png               a CSV of `fmpy simulate --output-file` as a PNG
    cosim build [--source DIR] [--force]           rebuild the FMUs of a source tree after a change
    cosim --version

``--flavour`` may stand before or after the command. Everything heavy (numpy, fmpy,
python-control, scipy, matplotlib, dask) is imported only by the command that needs it, so
``--help``, ``list``, ``--version`` and every refused argument answer at once; each refusal is
one line on stderr with exit status 2. Ctrl-C stops any command with one line and status 130.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from . import __version__, fmu_folder
from .arguments import (BadInput, OneLineParser, choose, input_file, integer_in, output_file, output_folder,
                        refuse, require_fmus)
from .run import EXPERIMENTS, INTERRUPTED, RC_CONTROLLERS, SIGNALS, default_jobs, run_command

#: the loops of ``cosim export-ssp`` and ``cosim show``: the keys of ``loop_systems()``, listed
#: here so that ``cosim list`` needs no import of the design modules (tests/test_cli.py checks
#: they agree)
LOOPS = (*RC_CONTROLLERS, "pid", *(f"{kind}-{path}" for path in ("line", "polygon", "circle", "corner")
                                  for kind in ("ccc", "uncoupled")))
#: flavours of FMUs the master runs (the FMI 3.0 archives are for other tools)
RUN_FLAVOURS = fmu_folder.FLAVOURS


def loop_systems() -> dict:
    """The papers' loops as the experiments run them, by name, each a function -> System."""
    from dataclasses import asdict

    from .design import pid
    from .design.ccc import GAIN_SETS
    from .loops import TWO_MASS_CONTROLLERS, two_mass_loop
    from .loops.contour import PATHS, ccc_loop, uncoupled_loop
    from .loops.shaped_pid import pid_gains, shaped_pid_loop

    systems = {controller: (lambda c=controller: two_mass_loop(c)) for controller in TWO_MASS_CONTROLLERS}
    systems["pid"] = lambda: shaped_pid_loop(pid_gains(pid.benchmark_design()), pid.BENCHMARK)
    for path in PATHS:
        systems[f"ccc-{path}"] = lambda p=path: ccc_loop(asdict(GAIN_SETS["paper_optimal"]), path=p)
        systems[f"uncoupled-{path}"] = lambda p=path: uncoupled_loop(asdict(GAIN_SETS["uncoupled"]), path=p)
    return systems


def loop_description(name: str) -> str:
    """One line on the loop ``name`` of LOOPS: which paper, which controller, which experiment."""
    if name in RC_CONTROLLERS:
        what = {"rc": "the repetitive controller", "pd": "the repetitive controller, repetition off (PD)",
                "lq": "the LQ controller"}[name]
        return f"paper 000's loop with {what} (cosim run rc)"
    if name == "pid":
        return "paper 001's loop: shaped input, root-locus PID with feedforward (cosim run pid)"
    kind, _, path = name.partition("-")
    controller = "the cross-coupled controller" if kind == "ccc" else "two uncoupled axis PIDs"
    return f"paper 002's loop on the {path} path with {controller} (cosim run ccc)"


def loop_stop_time(name: str) -> float:
    """How long the experiments run the loop ``name`` of ``loop_systems`` (s), on the 1 ms grid:
    the duration an SSP archive of it states, so another tool runs the same experiment."""
    from . import master
    from .experiments import ccc, pid, rc
    from .loops.contour import path_duration
    from .loops.shaped_pid import move_time

    if name in RC_CONTROLLERS:
        return rc.PERIODS * rc.PERIOD_S
    if name == "pid":
        return master.on_grid(move_time() + pid.WINDOW_S)
    path = name.partition("-")[2]
    return master.on_grid(path_duration(path) + (ccc.CORNER_SETTLE_S if path == "corner" else 0.0))


def export_loop(name: str, archive: str) -> int:
    """Write the loop ``name`` (one of LOOPS) to the SSP archive ``archive``; the exit status."""
    try:
        choose("loop", name, LOOPS)
        require_fmus()
        path = output_file(archive, ".ssp", "archive")
    except BadInput as error:
        return refuse("cosim export-ssp", error)
    from .ssp import export_ssp

    archive = export_ssp(loop_systems()[name](), path, name=name.replace("-", "_"), stop_time=loop_stop_time(name))
    print(f"wrote {archive}")
    return 0


# --- the other commands -----------------------------------------------------------------------

def list_command() -> int:
    print("experiments:", ", ".join(EXPERIMENTS))
    print("controllers of the rc loop:", ", ".join(RC_CONTROLLERS))
    print("loops (cosim show NAME: their FMUs, parameters and wiring; cosim export-ssp NAME FILE):",
          ", ".join(LOOPS))
    return 0


def _value_text(value) -> str:
    """A parameter value as a tool takes it: every digit of a float (it round-trips)."""
    return str(value).lower() if isinstance(value, bool) else repr(value)


def _differs_from_start(variable, value) -> bool:
    if variable.start is None:
        return True
    if variable.type == "Boolean":
        return bool(value) != (str(variable.start).lower() in ("true", "1"))
    return float(value) != float(variable.start)


def show_command(name: str) -> int:
    """``cosim show``: the loop's components (FMU, flavour, parameters that differ from the FMU's
    start values) and every connection with its units, in the order the ordered master passes
    them: what a user wires in a tool."""
    try:
        choose("loop", name, LOOPS)
        require_fmus()
    except BadInput as error:
        return refuse("cosim show", error)
    from .loop_fmus import ordered_connections
    from .system import model_description

    system = loop_systems()[name]()
    print(f"{name}: {loop_description(name)}; {loop_stop_time(name):g} s at a "
          f"{system.step * 1e3:g} ms step")
    print(f"FMUs: {fmu_folder.flavour()} flavour, in {fmu_folder.fmu_dir()}")
    print("components:")
    variables = {}
    width = max(len(component) for component in system.components)
    for component, spec in system.components.items():
        variables[component] = {v.name: v for v in model_description(spec.fmu).modelVariables}
        changed = [(parameter, value) for parameter, value in spec.parameters.items()
                   if _differs_from_start(variables[component][parameter], value)]
        print(f"  {component:<{width}}  {Path(spec.fmu).name}"
              + ("" if changed else "  (all parameters at their start values)"))
        for parameter, value in changed:
            variable = variables[component][parameter]
            unit = f" {variable.unit}" if variable.unit else ""
            print(f"  {'':<{width}}    {parameter} = {_value_text(value)}{unit} (start value {variable.start})")
    print("connections (output -> input, units; in the order the ordered master passes them):")
    pairs = ordered_connections(system)
    width = max(len(f"{src} -> {dst}") for src, dst in pairs)
    for src, dst in pairs:
        units = [variables[port.partition(".")[0]][port.partition(".")[2]].unit or "1" for port in (src, dst)]
        transformation = system.transformations.get(dst)
        if transformation:
            note = f", receives {transformation.factor!r} * {src} + {transformation.offset!r}"
        else:  # the master converts no unit: a tool that does would change the loop
            note = ", passed unchanged (no unit conversion)" if units[0] != units[1] else ""
        print(f"  {f'{src} -> {dst}':<{width}}  {units[0] if units[0] == units[1] else ' -> '.join(units)}{note}")
    return 0


def fmu_path_command(name: str | None, flavour: str) -> int:
    """Print the FMU folder of ``flavour``, or the path of the FMU ``name`` in it."""
    try:
        require_fmus()
        folder = fmu_folder.flavour_dir(flavour)
        if name is not None:
            choose("FMU", name, fmu_folder.available_fmus(folder))
    except (BadInput, fmu_folder.FmuFolderError) as error:
        return refuse("cosim fmu-path", error)
    print(folder if name is None else folder / f"{name}.fmu")
    return 0


def example_path_command(name: str | None) -> int:
    """Print the folder of the example input files, or the path of the example ``name``."""
    try:
        if name is not None:
            choose("example", name, fmu_folder.available_examples())
    except BadInput as error:
        return refuse("cosim example-path", error)
    print(fmu_folder.examples_dir() if name is None else fmu_folder.examples_dir() / name)
    return 0


def _platforms_line(platforms: list[str]) -> str:
    return ", ".join("C sources" if p == "c-code" else p for p in platforms)


def export_fmus_command(target: str, flavour: str) -> int:
    """``cosim export-fmus``: copy the FMUs of ``flavour`` into ``target``, saying which platforms
    each carries (as ``fmpy info`` lists them)."""
    try:
        require_fmus()
        source = fmu_folder.flavour_dir(flavour)
        names = fmu_folder.available_fmus(source)
        if not names:
            raise BadInput(f"no {flavour} FMUs in {source}; build them with `cosim build`")
        folder = output_folder(target, option="DIR")
        for name in names:
            if (folder / f"{name}.fmu").is_dir():
                raise BadInput(f"DIR {target}: {name}.fmu is a folder; remove it or choose another folder")
    except (BadInput, fmu_folder.FmuFolderError) as error:
        return refuse("cosim export-fmus", error)
    from fmpy import supported_platforms

    version = "3.0" if flavour == "fmi3" else "2.0"
    everywhere = None
    width = max(len(str(folder / f"{name}.fmu")) for name in names)
    for name in names:
        copy = folder / f"{name}.fmu"
        try:
            shutil.copyfile(source / f"{name}.fmu", copy)
        except OSError as error:
            print(f"cosim export-fmus: cannot write {copy}: {error.strerror or error}", file=sys.stderr)
            return 1
        platforms = supported_platforms(str(copy))
        everywhere = set(platforms) if everywhere is None else everywhere & set(platforms)
        print(f"{str(copy):<{width}}  FMI {version}, platforms: {_platforms_line(platforms)}")
    print(f"{len(names)} {flavour} FMUs (FMI {version} co-simulation) in {folder}")
    if flavour == "python":
        print("Python FMUs run their models in the host's Python 3.11 with numpy and scipy (README: "
              "What a host needs); for any other tool, export --flavour native")
    elif not {"win64"} <= everywhere:
        print("no win64 binaries: these FMUs were built without mingw-w64. For Windows, build them on "
              "Linux with it installed (apt-get install mingw-w64, then cosim build), or let your tool "
              "compile each FMU's sources/ (its C sources, listed in the modelDescription)")
    return 0


def plot_command(csv: str, png: str, variables: list[str] | None, fmu: str | None) -> int:
    from .csvplot import plot_csv

    try:
        source = input_file(csv, "CSV file")
        described = input_file(fmu, "FMU file") if fmu is not None else None
        target = output_file(png, ".png", "figure")
        written, note = plot_csv(source, target, variables, described)
    except BadInput as error:
        return refuse("cosim plot", error)
    print(f"wrote {written}{f' ({note})' if note else ''}")
    return 0


def _is_source_tree(folder: Path) -> bool:
    try:
        return (folder / "build.py").is_file() and (folder / "models").is_dir()
    except OSError:  # a name too long to stat is no source tree either
        return False


def build_command(source: str | None, force: bool) -> int:
    """Rebuild the FMUs of a source tree with its build.py (in a fresh process, so the build's
    imports stay out of this one); the exit status."""
    if source is not None and not source.strip():
        return refuse("cosim build", "--source '' is empty; allowed: the folder of a source tree")
    tree = Path(source).expanduser() if source else (fmu_folder.source_tree() or Path.cwd())
    if not _is_source_tree(tree):
        return refuse("cosim build", (
            f"{tree} is not a servo-fmu source tree (no build.py and models/). cosim build "
            f"rebuilds the FMUs after you change a model in models/: it needs a source tree (a "
            f"clone of the repository or the unpacked servo-fmu-{__version__}.tar.gz sdist; then "
            f"`cosim build --source DIR`), pythonfmu and a C compiler ($CC or gcc)"))
    compiler = os.environ.get("CC", "gcc").split()
    needs = [what for what, found in (
        ("pythonfmu (pip install pythonfmu==0.7.0)", importlib.util.find_spec("pythonfmu")),
        (f"a C compiler ({' '.join(compiler) or 'gcc'}: set $CC or install gcc)",
         compiler and shutil.which(compiler[0])))
        if not found]
    if needs:
        return refuse("cosim build", f"building the FMUs of {tree} needs {' and '.join(needs)}")
    build = subprocess.Popen([sys.executable, str(tree / "build.py"), *(["--force"] if force else [])],
                             cwd=tree)
    try:
        status = build.wait()
    except KeyboardInterrupt:
        # Ctrl-C reached the build too; a SIGINT sent to cosim alone is passed on
        build.send_signal(signal.SIGINT)
        build.wait()
        print(f"cosim build: interrupted; the FMUs of {tree} may be partly rebuilt (run it again)",
              file=sys.stderr)
        return INTERRUPTED
    built = (tree / "fmus").resolve()
    try:
        used = fmu_folder.fmu_dir().resolve()
    except fmu_folder.FmuFolderError:
        used = None
    if status == 0 and used != built:
        print(f"cosim uses the FMUs in {used}; to use the ones just built, set "
              f"{fmu_folder.ENVIRONMENT_VARIABLE}={built}")
    return status


# --- the command line -----------------------------------------------------------------------------

def _global_options(parser: argparse.ArgumentParser, top: bool) -> None:
    """The options every command takes before or after its name. Below the top, their default is
    to leave the top's value alone."""
    parser.add_argument("--flavour", choices=tuple(fmu_folder.EXPORT_FLAVOURS),
                        default=None if top else argparse.SUPPRESS,
                        help="the FMUs: python (default; their models in Python) or native (their C "
                             "twins); fmi3 (the native twins' FMI 3.0 archives) for export-fmus and "
                             "fmu-path")


def parser() -> OneLineParser:
    from . import sweep

    top = OneLineParser(prog="cosim", description="servo-fmu co-simulation experiments")
    top.add_argument("--version", action="version", version=f"cosim (servo-fmu) {__version__}")
    _global_options(top, top=True)
    commands = top.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = commands.add_parser("run", help="run an experiment and write its report")
    run.add_argument("experiment", help=f"one of {', '.join(EXPERIMENTS)}, or all")
    run.add_argument("--out", default="out", help="output folder (default out/)")
    run.add_argument("--controller", help=f"swap the rc loop's controller FMU ({', '.join(RC_CONTROLLERS)})")
    run.add_argument("--set", action="append", dest="settings", metavar="COMPONENT.PARAMETER=VALUE",
                     help="fix a parameter in every co-simulation of the run, e.g. plant.m1=3 "
                          "(repeatable; checked against the FMU's declared range first)")
    run.add_argument("--jobs", type=integer_in(1, 64),
                     help=f"processes running experiments at once for `all`, longest first (default: "
                          f"one per core, at most one per experiment: {default_jobs()} here)")
    run.add_argument("--timing", action="store_true",
                     help="print the time spent in each FMU instance's get, set and doStep calls, "
                          "and in the co-simulations")
    commands.add_parser("list", help="list the experiments, controllers and loops")
    show = commands.add_parser("show", help="a loop's FMUs, parameters and connections with units")
    show.add_argument("loop", help="a loop name (see `cosim list`)")
    sweep.add_sweep_command(commands)
    export = commands.add_parser("export-ssp", help="write a paper's loop as an SSP 1.0 archive")
    export.add_argument("loop", help="a loop name (see `cosim list`)")
    export.add_argument("archive", help="the .ssp file to write")
    fmus = commands.add_parser("export-fmus", help="copy the FMUs into a folder for a tool, with their "
                                                   "platforms (--flavour native for any FMI tool)")
    fmus.add_argument("folder", metavar="DIR", help="the folder to copy them into")
    where = commands.add_parser(
        "fmu-path", help="print the FMU folder, or one FMU's path (fmpy simulate $(cosim fmu-path X))",
        description="The FMU folder is $COSIM_FMU_DIR if set, else the FMUs installed with the "
                    "package, else fmus/ of the source tree the package runs from.")
    where.add_argument("name", nargs="?", help="an FMU's model name, e.g. TwoMassPlant")
    examples = commands.add_parser("example-path", help="print the examples folder, or one example "
                                                        "input file's path (voltage_step.csv)")
    examples.add_argument("name", nargs="?", help="an example's file name, e.g. voltage_step.csv")
    plot = commands.add_parser("plot", help="save a CSV of results (fmpy simulate --output-file) "
                                            "as a PNG, no display needed")
    plot.add_argument("csv", help="a CSV file whose first column is time")
    plot.add_argument("png", help="the .png file to write")
    plot.add_argument("--variables", nargs="+", metavar="NAME", help="the columns to plot (default all)")
    plot.add_argument("--fmu", help="the FMU that wrote the CSV, for the title and units (default: the "
                                    "package's FMU whose outputs the columns are, if one is)")
    build = commands.add_parser("build", help="rebuild the FMUs of a source tree (after changing a model)")
    build.add_argument("--source", metavar="DIR",
                       help="the source tree (default: the one cosim runs from, else the current folder)")
    build.add_argument("--force", action="store_true", help="rebuild every FMU")
    for command in commands.choices.values():
        _global_options(command, top=False)
    return top


#: the commands that hand out FMUs for other tools, and so take --flavour fmi3
EXPORTING = ("export-fmus", "fmu-path")


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.flavour == "fmi3" and args.command not in EXPORTING:
        return refuse(f"cosim {args.command}", f"--flavour fmi3: the FMI 3.0 FMUs are for other tools "
                                               f"({', '.join(f'cosim {c}' for c in EXPORTING)}); this "
                                               f"command runs {' or '.join(RUN_FLAVOURS)}")
    if args.flavour in RUN_FLAVOURS:
        os.environ[fmu_folder.FLAVOUR_VARIABLE] = args.flavour  # the processes it starts too
    SIGNALS.install_interrupt()
    try:
        return _dispatch(args)
    except KeyboardInterrupt:
        print(f"cosim {args.command}: interrupted", file=sys.stderr)
        return INTERRUPTED
    except BrokenPipeError:  # `cosim show rc | head`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _dispatch(args) -> int:
    if args.command == "sweep":
        from . import sweep

        return sweep.run_sweep_command(args)
    if args.command == "export-ssp":
        return export_loop(args.loop, args.archive)
    if args.command == "list":
        return list_command()
    if args.command == "show":
        return show_command(args.loop)
    if args.command in EXPORTING:
        try:
            flavour = args.flavour or fmu_folder.flavour()
        except fmu_folder.FmuFolderError as error:
            return refuse(f"cosim {args.command}", error)
        if args.command == "export-fmus":
            return export_fmus_command(args.folder, flavour)
        return fmu_path_command(args.name, flavour)
    if args.command == "example-path":
        return example_path_command(args.name)
    if args.command == "plot":
        return plot_command(args.csv, args.png, args.variables, args.fmu)
    if args.command == "build":
        return build_command(args.source, args.force)
    return run_command(args.experiment, args.out, args.controller, args.timing, args.settings, args.jobs)


if __name__ == "__main__":
    sys.exit(main())
