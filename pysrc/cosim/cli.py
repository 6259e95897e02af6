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
import contextlib
import importlib
import importlib.util
import io
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from . import __version__, fmu_folder
from .arguments import (BadInput, OneLineParser, claim_folder, input_file, integer_in, output_file,
                        output_folder, refuse, writable_outputs)

#: the experiments of ``cosim run`` (modules of cosim.experiments)
EXPERIMENTS = ("rc", "pid", "ccc")
#: the controllers of paper 000's loop: the keys of cosim.loops.TWO_MASS_CONTROLLERS
RC_CONTROLLERS = ("rc", "pd", "lq")
#: the loops of ``cosim export-ssp`` and ``cosim show``: the keys of ``loop_systems()``, listed
#: here so that ``cosim list`` needs no import of the design modules (tests/test_cli.py checks
#: they agree)
LOOPS = (*RC_CONTROLLERS, "pid", *(f"{kind}-{path}" for path in ("line", "polygon", "circle", "corner")
                                  for kind in ("ccc", "uncoupled")))
#: the FMUs each component has in an experiment's co-simulations: what ``--set`` is checked
#: against before any work (tests/test_cli.py checks it against what the runs simulate)
EXPERIMENT_COMPONENTS = {
    "rc": {"ref": ("PeriodicReference",), "ctrl": ("RepetitiveController", "LQController"),
           "plant": ("TwoMassPlant",)},
    "pid": {"ref": ("ShapedReference",), "ctrl": ("PIDController",), "plant": ("TwoMassPlant",)},
    "ccc": {"ref": ("ContourReference",), "ctrl": ("CrossCoupledController",),
            "ctrl_x": ("PIDController",), "ctrl_y": ("PIDController",), "x": ("ServoAxis",),
            "y": ("ServoAxis",)},
}
#: the experiments by their work, longest first: the order parallel processes start in
LONGEST_FIRST = ("ccc", "pid", "rc")
#: flavours of FMUs the master runs (the FMI 3.0 archives are for other tools)
RUN_FLAVOURS = fmu_folder.FLAVOURS
INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a process Ctrl-C ended


class _Signals:
    """Ctrl-C (SIGINT) and SIGTERM as they reach this process: remembered, then raised as
    KeyboardInterrupt (SIGINT) or SystemExit (SIGTERM, where installed). A Python FMU turns an
    exception raised inside its code into an FMU error, so the command asks ``requested``
    whether a failed call was in fact the user stopping it."""

    def __init__(self):
        self.requested: str | None = None

    def install_interrupt(self) -> None:
        signal.signal(signal.SIGINT, self._interrupt)

    def install_termination(self) -> None:
        signal.signal(signal.SIGTERM, self._terminate)

    def _interrupt(self, signum, frame):
        self.requested = "interrupted"
        raise KeyboardInterrupt

    def _terminate(self, signum, frame):
        self.requested = "terminated"
        raise SystemExit(128 + signum)


_SIGNALS = _Signals()


class _Writes:
    """The file this process last opened for writing (seen through an audit hook): a write that
    fails part-way (a full disk, a file size limit) raises an OSError that names no file, and the
    one-line message names this one."""

    def __init__(self):
        self.last: str | None = None
        self.watching = False

    def watch(self) -> None:
        if not self.watching:
            sys.addaudithook(self._hook)
            self.watching = True

    def _hook(self, event: str, args) -> None:
        if event != "open" or not isinstance(args[0], (str, os.PathLike)):
            return
        mode, flags = args[1], args[2]
        if (any(c in mode for c in "wax+") if isinstance(mode, str)
                else bool(flags & (os.O_WRONLY | os.O_RDWR))):
            self.last = os.fspath(args[0])


_WRITES = _Writes()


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


# --- cosim run ----------------------------------------------------------------------------------

def _experiment_fmus(experiment: str, controller: str | None) -> dict[str, list[Path]]:
    """Component name -> the FMU files it has in the co-simulations of ``experiment``."""
    names = dict(EXPERIMENT_COMPONENTS[experiment])
    if controller is not None:
        from .loops import TWO_MASS_CONTROLLERS

        names["ctrl"] = (TWO_MASS_CONTROLLERS[controller][0],)
    return {component: [fmu_folder.fmu(name) for name in fmus] for component, fmus in names.items()}


def _checked_settings(texts: list[str], names: list[str], controller: str | None):
    """The --set values, checked against the FMUs of the experiments ``names`` (each setting must
    fit at least one of them) and then by the FMUs themselves; raises BadInput."""
    from . import run_settings

    fmus: dict[str, list[Path]] = {}
    for name in names:
        for component, paths in _experiment_fmus(name, controller).items():
            fmus.setdefault(component, [])
            fmus[component] += [path for path in paths if path not in fmus[component]]
    try:
        settings = run_settings.checked(texts, fmus)
    except run_settings.SettingError as error:
        raise BadInput(str(error)) from None
    refusal = _in_a_fork(lambda: _probe(run_settings.probe_systems(settings, fmus)))
    if refusal:
        raise BadInput(refusal)
    return settings


def _probe(systems) -> str | None:
    """One step of each one-component System: the first refusal by its FMU, in words, or None."""
    from .master import SimulationError, simulate

    for system in systems:
        [(component, probed)] = system.components.items()
        try:
            simulate(system, stop_time=system.step)
        except SimulationError as error:
            values = ", ".join(f"{component}.{k}={v}" for k, v in probed.parameters.items())
            return f"--set {values}: {probed.fmu.name} refuses it: {error}"
    return None


def _in_a_fork(function):
    """``function()`` in a forked process, its value sent back: the FMUs it runs are unpacked and
    loaded there, so that the experiments' processes forked from this one later start with no
    FMU state of it (they would unpack into one shared folder)."""
    import multiprocessing

    context = multiprocessing.get_context("fork")
    reader, writer = context.Pipe(duplex=False)
    scratch = tempfile.mkdtemp(prefix="cosim_probe_")

    def run():
        tempfile.tempdir = scratch
        writer.send(function())

    process = context.Process(target=run, name="cosim probe")
    try:
        process.start()
        writer.close()
        try:
            value = reader.recv()
        except EOFError:
            raise BadInput(f"the check of the --set values ended with status {process.exitcode}") from None
        process.join()
        return value
    finally:
        if process.is_alive():
            process.terminate()
            process.join()
        shutil.rmtree(scratch, ignore_errors=True)


def _setting_rows(experiment: str, controller: str | None) -> list:
    """Run-information rows recording each --set that concerns ``experiment`` and how many of its
    co-simulations it reached."""
    from . import run_settings
    from .report import Row

    tally = run_settings.tally()
    components = _experiment_fmus(experiment, controller)
    rows = []
    for setting in run_settings.settings():
        if setting.component in components:
            reached = tally.reached.get(setting.name, 0)
            rows.append(Row(f"run.set.{setting.name}", setting.unit, None, setting.value, "",
                            f"--set: in {reached} of this run's {tally.count} co-simulations, in place "
                            f"of the start value {setting.start} and of any value the experiment "
                            f"gives it; rows computed without co-simulating are unchanged"))
    return rows


def run_experiment(name: str, out_dir: Path, controller: str | None = None) -> list:
    """Run one experiment, write its report into out_dir, print its table; returns its rows."""
    from . import report, run_settings

    run_settings.use(run_settings.settings())  # this experiment's own tally
    module = importlib.import_module(f".experiments.{name}", __package__)
    rows, text, figure_names = (module.run(out_dir, controller) if controller
                                else module.run(out_dir))
    rows = rows + _setting_rows(name, controller)
    report.write_report(out_dir, name, rows, text, figure_names)
    report.print_table(name, rows)
    print(f"report: {out_dir / 'report.md'}")
    return rows


def _failure(error: BaseException) -> str:
    """One line for a run that failed: an FMU's refusal, or a file that could not be written."""
    if isinstance(error, OSError):
        where = error.filename if error.filename is not None else _WRITES.last or "a file of the run"
        return f"cannot write {where}: {error.strerror or error}"
    return str(error)


def _folders(experiment: str, out: str) -> dict[str, Path]:
    """Experiment -> its output folder, each created, checked and locked (held until exit)."""
    top = output_folder(out)
    if experiment != "all":
        folders = {experiment: top}
    else:
        folders = {name: output_folder(str(top / name), option=f"--out {out}: the folder {name}/")
                   for name in EXPERIMENTS}
    for name, folder in folders.items():
        writable_outputs(folder)
        _HELD_FOLDERS.append(claim_folder(folder))
    return folders


_HELD_FOLDERS: list = []  # the locks of this run's output folders, held until the process ends


def run_command(experiment: str, out: str, controller: str | None, timing: bool,
                settings: list[str] | None = None, jobs: int | None = None) -> int:
    """``cosim run``: check everything, then run the experiment(s); the exit status."""
    try:
        _choose("experiment", experiment, (*EXPERIMENTS, "all"))
        if controller is not None:
            if experiment != "rc":
                raise BadInput("--controller swaps the controller of the rc loop; "
                               "use it with `cosim run rc`")
            _choose("controller", controller, RC_CONTROLLERS)
        _require_fmus()
        names = list(EXPERIMENTS) if experiment == "all" else [experiment]
        from . import run_settings

        run_settings.use(_checked_settings(settings, names, controller) if settings else ())
        folders = _folders(experiment, out)
    except BadInput as error:
        return refuse("cosim run", error)
    for setting in run_settings.settings():
        print(f"--set {setting.text()}: in every co-simulation that has {setting.component} with "
              f"{setting.parameter}")
    jobs = min(jobs or default_jobs(), len(names))
    _WRITES.watch()
    started = time.perf_counter()
    if jobs > 1:
        status, timings, tallies = _run_in_processes(names, folders, controller, timing, jobs)
    else:
        status, timings, tallies = _run_here(names, folders, controller, timing)
    if timing and status == 0:
        from . import master

        print("\n".join(master.timing_table(timings)))
        print("experiments: " + ", ".join(f"{name} {seconds:.2f} s" for name, (_, seconds) in tallies.items())
              + " (each from its start to its report, in its process)")
        print(f"{sum(t.count for t, _ in tallies.values())} co-simulations took "
              f"{sum(t.seconds for t, _ in tallies.values()):.2f} s (instantiation to free, summed); the "
              f"run took {time.perf_counter() - started:.2f} s in {jobs} process{'es' if jobs > 1 else ''}")
    return status


def default_jobs() -> int:
    """Processes for ``cosim run all``: one per experiment, at most one more than the cores this
    process may use (three on two cores: while the short ones end, the long one runs on)."""
    return min(len(EXPERIMENTS), len(os.sched_getaffinity(0)) + 1)


def _stopped(finished: list[str], names: list[str]) -> str:
    left = [name for name in names if name not in finished]
    return (f"{_SIGNALS.requested or 'interrupted'}; finished: {', '.join(finished) or 'none'}; "
            f"not finished: {', '.join(left)} (a folder of one not finished may hold some of its files)")


def _run_here(names, folders, controller, timing):
    """The experiments one after the other in this process: (status, timing logs, experiment ->
    (its co-simulations' tally, its wall time in s))."""
    from . import master, run_settings
    from .master import SimulationError
    from .system import WiringError

    timings = master.log_timing() if timing else []
    finished, tallies = [], {}
    try:
        for name in names:
            started = time.perf_counter()
            run_experiment(name, folders[name], controller)
            finished.append(name)
            tallies[name] = (run_settings.tally(), time.perf_counter() - started)
    except KeyboardInterrupt:
        print(f"cosim run: {_stopped(finished, names)}", file=sys.stderr)
        return INTERRUPTED, timings, tallies
    except SystemExit as stop:  # SIGTERM, which the master turns into SystemExit(143)
        if stop.code == 128 + signal.SIGTERM:
            _SIGNALS.requested = "terminated"
            print(f"cosim run: {_stopped(finished, names)}", file=sys.stderr)
        raise
    except (SimulationError, WiringError, OSError) as error:
        if _SIGNALS.requested:  # Ctrl-C inside a Python FMU's code: an FMU error to the master
            print(f"cosim run: {_stopped(finished, names)}", file=sys.stderr)
            return INTERRUPTED, timings, tallies
        print(f"cosim run: {_failure(error)}", file=sys.stderr)
        return 1, timings, tallies
    return 0, timings, tallies


def _child(name, folder, controller, timing, writer, scratch) -> None:
    """One experiment in a forked process: its printed table, timings and tally go back through
    ``writer``; its unpacked FMUs into ``scratch``, which the parent removes. Ctrl-C is the
    parent's to handle (it stops the children with SIGTERM, which unwinds every run)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tempfile.tempdir = scratch
    from . import master, run_settings
    from .master import SimulationError
    from .system import WiringError

    printed = io.StringIO()
    timings = master.log_timing() if timing else []
    started = time.perf_counter()
    try:
        with contextlib.redirect_stdout(printed):
            run_experiment(name, folder, controller)
        writer.send(("done", printed.getvalue(), timings, (run_settings.tally(), time.perf_counter() - started)))
    except (SimulationError, WiringError, OSError) as error:
        if _SIGNALS.requested:
            raise SystemExit(128 + signal.SIGTERM) from None
        writer.send(("failed", printed.getvalue(), _failure(error), None))


def _run_in_processes(names, folders, controller, timing, jobs):
    """The experiments in up to ``jobs`` forked processes at once, longest first; their tables
    printed in the order of ``names``: (status, timing logs, experiment -> (tally, wall time))."""
    import multiprocessing
    from multiprocessing.connection import wait

    # imported once here, so that every process starts with numpy, scipy, python-control,
    # matplotlib and fmpy loaded instead of importing them again
    for name in names:
        importlib.import_module(f".experiments.{name}", __package__)
    context = multiprocessing.get_context("fork")
    scratch = tempfile.mkdtemp(prefix="cosim_run_")
    _SIGNALS.install_termination()
    pending = [name for name in LONGEST_FIRST if name in names]
    running: dict = {}  # reader -> (name, process)
    results: dict[str, tuple] = {}
    printed_upto = 0
    try:
        while pending or running:
            while pending and len(running) < jobs:
                name = pending.pop(0)
                reader, writer = context.Pipe(duplex=False)
                process = context.Process(target=_child, name=f"cosim run {name}",
                                          args=(name, folders[name], controller, timing, writer, scratch))
                process.start()
                writer.close()
                running[reader] = (name, process)
            for reader in wait(list(running)):
                name, process = running.pop(reader)
                try:
                    results[name] = reader.recv()
                except EOFError:
                    process.join()
                    results[name] = ("failed", "", f"the process of {name} ended with status "
                                                    f"{process.exitcode} and no report", None)
                process.join()
                reader.close()
            while printed_upto < len(names) and names[printed_upto] in results:
                print(results[names[printed_upto]][1], end="", flush=True)
                printed_upto += 1
    except (KeyboardInterrupt, SystemExit) as stop:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut the clean-up short
        finished = [name for name in names if name in results and results[name][0] == "done"]
        _stop_children([process for _, process in running.values()])
        print(f"cosim run: {_stopped(finished, names)}", file=sys.stderr)
        return (INTERRUPTED if isinstance(stop, KeyboardInterrupt) else stop.code), [], {}
    finally:
        _stop_children([process for _, process in running.values()])
        shutil.rmtree(scratch, ignore_errors=True)
    failures = [results[name][2] for name in names if results[name][0] == "failed"]
    for failure in failures:
        print(f"cosim run: {failure}", file=sys.stderr)
    timings = [entry for name in names if results[name][0] == "done" for entry in results[name][2]]
    tallies = {name: results[name][3] for name in names if results[name][0] == "done"}
    return (1 if failures else 0), timings, tallies


def _stop_children(processes) -> None:
    """SIGTERM to each process still running (each unwinds its runs, freeing every FMU instance),
    then wait for it; one that does not end within a minute is killed."""
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(60)
        if process.is_alive():
            process.kill()
            process.join()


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
        _choose("loop", name, LOOPS)
        _require_fmus()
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
        _require_fmus()
        folder = fmu_folder.flavour_dir(flavour)
        if name is not None:
            _choose("FMU", name, fmu_folder.available_fmus(folder))
    except (BadInput, fmu_folder.FmuFolderError) as error:
        return refuse("cosim fmu-path", error)
    print(folder if name is None else folder / f"{name}.fmu")
    return 0


def example_path_command(name: str | None) -> int:
    """Print the folder of the example input files, or the path of the example ``name``."""
    try:
        if name is not None:
            _choose("example", name, fmu_folder.available_examples())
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
        _require_fmus()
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
            print(f"cosim export-fmus: {_failure(error)}", file=sys.stderr)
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
                     help=f"processes running experiments at once for `all` (default: one per "
                          f"experiment, at most one more than the cores: {default_jobs()} here)")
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
    _SIGNALS.install_interrupt()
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
