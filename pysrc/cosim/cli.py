"""The ``cosim`` command.

    cosim run rc [--controller lq] [--out DIR]     paper 000 (or its loop with another controller)
    cosim run all [--out DIR]                      every experiment, each in DIR/<name>/
    cosim list                                     the experiments, controllers and loops
    cosim sweep rc --samples 200 [--scheduler ADDR] Monte Carlo over the paper's uncertainty (dask)
    cosim export-ssp ccc-circle loop.ssp           a paper's loop as an SSP archive for other tools
    cosim fmu-path [TwoMassPlant]                  where the FMUs are (see cosim.fmu_folder)
    cosim plot result.csv result.png               a CSV of `fmpy simulate --output-file` as a PNG
    cosim build [--source DIR] [--force]           rebuild the FMUs of a source tree after a change
    cosim --version

Everything heavy (numpy, fmpy, python-control, scipy, matplotlib, dask) is imported only by the
command that needs it, so ``--help``, ``list``, ``--version`` and every refused argument answer
at once; each refusal is one line on stderr with exit status 2.
"""
from __future__ import annotations

import importlib
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

from . import __version__, fmu_folder
from .arguments import BadInput, OneLineParser, input_file, output_file, output_folder, refuse

#: the experiments of ``cosim run`` (modules of cosim.experiments)
EXPERIMENTS = ("rc", "pid", "ccc")
#: the controllers of paper 000's loop: the keys of cosim.loops.TWO_MASS_CONTROLLERS
RC_CONTROLLERS = ("rc", "pd", "lq")
#: the loops of ``cosim export-ssp``: the keys of ``loop_systems()``, listed here so that
#: ``cosim list`` needs no import of the design modules (tests/test_cli.py checks they agree)
LOOPS = (*RC_CONTROLLERS, "pid", *(f"{kind}-{path}" for path in ("line", "polygon", "circle", "corner")
                                  for kind in ("ccc", "uncoupled")))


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


def _choose(what: str, value: str, allowed) -> None:
    if value not in allowed:
        raise BadInput(f"unknown {what} {value!r}; choose one of: {', '.join(allowed)}")


def _require_fmus() -> None:
    message = fmu_folder.missing_fmus_message()
    if message:
        raise BadInput(message)


def export_loop(name: str, archive: str) -> int:
    """Write the loop ``name`` (one of LOOPS) to the SSP archive ``archive``; the exit status."""
    try:
        _choose("loop", name, LOOPS)
        _require_fmus()
        path = output_file(archive, ".ssp", "archive")
    except BadInput as error:
        return refuse("cosim export-ssp", error)
    from .ssp import export_ssp

    archive = export_ssp(loop_systems()[name](), path, name=name.replace("-", "_"), stop_time=loop_stop_time(name))
    print(f"wrote {archive}")
    return 0


def run_experiment(name: str, out_dir: Path, controller: str | None = None) -> list:
    """Run one experiment, write its report into out_dir, print its table; returns its rows."""
    from . import report

    module = importlib.import_module(f".experiments.{name}", __package__)
    rows, text, figure_names = (module.run(out_dir, controller) if controller
                                else module.run(out_dir))
    report.write_report(out_dir, name, rows, text, figure_names)
    report.print_table(name, rows)
    print(f"report: {out_dir / 'report.md'}")
    return rows


def run_command(experiment: str, out: str, controller: str | None, timing: bool) -> int:
    """``cosim run``: check everything, then run the experiment(s); the exit status."""
    try:
        _choose("experiment", experiment, (*EXPERIMENTS, "all"))
        if controller is not None:
            if experiment != "rc":
                raise BadInput("--controller swaps the controller of the rc loop; "
                               "use it with `cosim run rc`")
            _choose("controller", controller, RC_CONTROLLERS)
        _require_fmus()
        out_dir = output_folder(out)
    except BadInput as error:
        return refuse("cosim run", error)
    from . import master
    from .master import SimulationError
    from .system import WiringError

    names = list(EXPERIMENTS) if experiment == "all" else [experiment]
    timings = master.log_timing() if timing else None
    try:
        for name in names:
            run_experiment(name, out_dir / name if experiment == "all" else out_dir, controller)
    except (SimulationError, WiringError) as error:
        print(f"cosim run: {error}", file=sys.stderr)
        return 1
    if timings is not None:
        print("\n".join(master.timing_table(timings)))
    return 0


def list_command() -> int:
    print("experiments:", ", ".join(EXPERIMENTS))
    print("controllers of the rc loop:", ", ".join(RC_CONTROLLERS))
    print("loops for export-ssp:", ", ".join(LOOPS))
    return 0


def fmu_path_command(name: str | None) -> int:
    """Print the FMU folder, or the path of the FMU ``name`` in it."""
    try:
        _require_fmus()
        if name is not None:
            _choose("FMU", name, fmu_folder.available_fmus())
    except BadInput as error:
        return refuse("cosim fmu-path", error)
    print(fmu_folder.fmu_dir() if name is None else fmu_folder.fmu(name))
    return 0


def plot_command(csv: str, png: str, variables: list[str] | None) -> int:
    from .csvplot import plot_csv

    try:
        source = input_file(csv, "CSV file")
        target = output_file(png, ".png", "figure")
        written = plot_csv(source, target, variables)
    except BadInput as error:
        return refuse("cosim plot", error)
    print(f"wrote {written}")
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
    status = subprocess.call([sys.executable, str(tree / "build.py"), *(["--force"] if force else [])],
                             cwd=tree)
    built = (tree / "fmus").resolve()
    try:
        used = fmu_folder.fmu_dir().resolve()
    except fmu_folder.FmuFolderError:
        used = None
    if status == 0 and used != built:
        print(f"cosim uses the FMUs in {used}; to use the ones just built, set "
              f"{fmu_folder.ENVIRONMENT_VARIABLE}={built}")
    return status


def parser() -> OneLineParser:
    from . import sweep

    top = OneLineParser(prog="cosim", description="servo-fmu co-simulation experiments")
    top.add_argument("--version", action="version", version=f"cosim (servo-fmu) {__version__}")
    top.add_argument("--flavour", choices=("python", "native"), default=None,
                     help="the FMUs to run: python (default; their models in Python) or native (their C twins)")
    commands = top.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = commands.add_parser("run", help="run an experiment and write its report")
    run.add_argument("experiment", help=f"one of {', '.join(EXPERIMENTS)}, or all")
    run.add_argument("--out", default="out", help="output folder (default out/)")
    run.add_argument("--controller", help=f"swap the rc loop's controller FMU ({', '.join(RC_CONTROLLERS)})")
    run.add_argument("--timing", action="store_true",
                     help="print the time spent in each FMU instance's get, set and doStep calls")
    commands.add_parser("list", help="list the experiments, controllers and loops")
    sweep.add_sweep_command(commands)
    export = commands.add_parser("export-ssp", help="write a paper's loop as an SSP 1.0 archive")
    export.add_argument("loop", help="a loop name (see `cosim list`)")
    export.add_argument("archive", help="the .ssp file to write")
    where = commands.add_parser(
        "fmu-path", help="print the FMU folder, or one FMU's path (fmpy simulate $(cosim fmu-path X))",
        description="The FMU folder is $COSIM_FMU_DIR if set, else the FMUs installed with the "
                    "package, else fmus/ of the source tree the package runs from.")
    where.add_argument("name", nargs="?", help="an FMU's model name, e.g. TwoMassPlant")
    plot = commands.add_parser("plot", help="save a CSV of results (fmpy simulate --output-file) "
                                            "as a PNG, no display needed")
    plot.add_argument("csv", help="a CSV file whose first column is time")
    plot.add_argument("png", help="the .png file to write")
    plot.add_argument("--variables", nargs="+", metavar="NAME", help="the columns to plot (default all)")
    build = commands.add_parser("build", help="rebuild the FMUs of a source tree (after changing a model)")
    build.add_argument("--source", metavar="DIR",
                       help="the source tree (default: the one cosim runs from, else the current folder)")
    build.add_argument("--force", action="store_true", help="rebuild every FMU")
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.flavour:
        from .fmu_folder import set_flavour

        set_flavour(args.flavour)
    if args.command == "sweep":
        from . import sweep

        return sweep.run_sweep_command(args)
    if args.command == "export-ssp":
        return export_loop(args.loop, args.archive)
    if args.command == "list":
        return list_command()
    if args.command == "fmu-path":
        return fmu_path_command(args.name)
    if args.command == "plot":
        return plot_command(args.csv, args.png, args.variables)
    if args.command == "build":
        return build_command(args.source, args.force)
    return run_command(args.experiment, args.out, args.controller, args.timing)


if __name__ == "__main__":
    sys.exit(main())
