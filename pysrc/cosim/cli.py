"""The ``cosim`` command.

    cosim run rc [--controller lq] [--out DIR]     paper 000 (or its loop with another controller)
    cosim run all [--out DIR]                      every experiment, each in DIR/<name>/
    cosim list                                     the experiments and controllers
    cosim sweep rc --samples 200 [--scheduler ADDR] Monte Carlo over the paper's uncertainty (dask)
    cosim export-ssp ccc-circle loop.ssp           a paper's loop as an SSP archive for other tools
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import asdict
from pathlib import Path

from . import master, report, sweep
from .loops import TWO_MASS_CONTROLLERS, fmu_dir
from .master import SimulationError
from .system import WiringError


def _experiments():
    from .experiments import ccc, pid, rc

    return {"rc": rc, "pid": pid, "ccc": ccc}


def _fmus_missing() -> bool:
    """True (and says so on stderr) when the FMU folder holds no FMU yet."""
    if any(fmu_dir().glob("*.fmu")):
        return False
    print(f"cosim: no FMUs in {fmu_dir()}; run `python build.py` first", file=sys.stderr)
    return True


def loop_systems() -> dict:
    """The papers' loops as the experiments run them, by name, each a function -> System."""
    from .design import pid
    from .design.ccc import GAIN_SETS
    from .loops import two_mass_loop
    from .loops_contour import PATHS, ccc_loop, uncoupled_loop
    from .loops_pid import pid_gains, shaped_pid_loop

    systems = {controller: (lambda c=controller: two_mass_loop(c)) for controller in TWO_MASS_CONTROLLERS}
    systems["pid"] = lambda: shaped_pid_loop(pid_gains(pid.benchmark_design()), pid.BENCHMARK)
    for path in PATHS:
        systems[f"ccc-{path}"] = lambda p=path: ccc_loop(asdict(GAIN_SETS["paper_optimal"]), path=p)
        systems[f"uncoupled-{path}"] = lambda p=path: uncoupled_loop(asdict(GAIN_SETS["uncoupled"]), path=p)
    return systems


def export_loop(name: str, path: Path) -> int:
    """Write the loop ``name`` of ``loop_systems`` to the SSP archive ``path``; the exit status."""
    from .ssp import export_ssp

    systems = loop_systems()
    if name not in systems:
        print(f"cosim: unknown loop {name!r}; choose one of: {', '.join(systems)}", file=sys.stderr)
        return 2
    if path.suffix != ".ssp":
        print(f"cosim: the archive {path} must end in .ssp", file=sys.stderr)
        return 2
    if _fmus_missing():
        return 2
    path.parent.mkdir(parents=True, exist_ok=True)
    print(f"wrote {export_ssp(systems[name](), path, name=name.replace('-', '_'))}")
    return 0


def run_experiment(name: str, out_dir: Path, controller: str | None = None) -> list[report.Row]:
    """Run one experiment, write its report into out_dir, print its table; returns its rows."""
    module = _experiments()[name]
    rows, text, figure_names = (module.run(out_dir, controller) if controller
                                else module.run(out_dir))
    report.write_report(out_dir, name, rows, text, figure_names)
    report.print_table(name, rows)
    print(f"report: {out_dir / 'report.md'}")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cosim", description="servo-fmu co-simulation experiments")
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run an experiment and write its report")
    run.add_argument("experiment", help="an experiment name (see `cosim list`) or `all`")
    run.add_argument("--out", type=Path, default=Path("out"), help="output directory (default out/)")
    run.add_argument("--controller", help="swap the loop's controller FMU (rc: rc, pd, lq)")
    run.add_argument("--timing", action="store_true",
                     help="print the time spent in each FMU instance's get, set and doStep calls")
    commands.add_parser("list", help="list the experiments, controllers and loops")
    sweep.add_sweep_command(commands)
    export = commands.add_parser("export-ssp", help="write a paper's loop as an SSP 1.0 archive")
    export.add_argument("loop", help="a loop name (see `cosim list`)")
    export.add_argument("archive", type=Path, help="the .ssp file to write")
    args = parser.parse_args(argv)
    if args.command == "sweep":
        return sweep.run_sweep_command(args)
    if args.command == "export-ssp":
        return export_loop(args.loop, args.archive)

    experiments = _experiments()
    if args.command == "list":
        print("experiments:", ", ".join(experiments))
        print("controllers of the rc loop:", ", ".join(TWO_MASS_CONTROLLERS))
        print("loops for export-ssp:", ", ".join(loop_systems()))
        return 0
    if args.experiment != "all" and args.experiment not in experiments:
        parser.error(f"unknown experiment {args.experiment!r}; choose one of: "
                     f"{', '.join(experiments)}, all")
    if args.controller is not None and args.experiment != "rc":
        parser.error("--controller swaps the controller of the rc loop; use it with `cosim run rc`")
    if args.controller is not None and args.controller not in TWO_MASS_CONTROLLERS:
        parser.error(f"unknown controller {args.controller!r}; choose one of: "
                     f"{', '.join(TWO_MASS_CONTROLLERS)}")
    if _fmus_missing():
        return 2
    names = list(experiments) if args.experiment == "all" else [args.experiment]
    timings = master.log_timing() if args.timing else None
    try:
        for name in names:
            out_dir = args.out / name if args.experiment == "all" else args.out
            run_experiment(name, out_dir, args.controller)
    except (SimulationError, WiringError) as error:
        print(f"cosim: {error}", file=sys.stderr)
        return 1
    if timings is not None:
        print("\n".join(master.timing_table(timings)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
