"""``cosim run``: the experiments, in this process or in parallel forked ones, with their
``--set`` values, output folders checked and locked, and Ctrl-C or SIGTERM stopping it in one line.

    cosim run rc [--controller lq] [--out DIR] [--set plant.m1=3]
    cosim run all [--out DIR] [--jobs N] [--timing]

Light at import, as the rest of the command line: the experiments and what they need are
imported when a run starts.
"""
from __future__ import annotations

import contextlib
import importlib
import io
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

from . import fmu_folder
from .arguments import BadInput, choose, claim_folder, output_folder, refuse, require_fmus, writable_outputs

#: the experiments of ``cosim run`` (modules of cosim.experiments)
EXPERIMENTS = ("rc", "pid", "ccc")
#: the controllers of paper 000's loop: the keys of cosim.loops.TWO_MASS_CONTROLLERS
RC_CONTROLLERS = ("rc", "pd", "lq")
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
INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a process Ctrl-C ended


class Signals:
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


SIGNALS = Signals()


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
        folders = {name: output_folder(str(top / name), option=f"--out {out}, its folder")
                   for name in EXPERIMENTS}
    for folder in folders.values():  # all checked before any is locked
        writable_outputs(folder)
    for folder in folders.values():
        _HELD_FOLDERS.append(claim_folder(folder))
    return folders


_HELD_FOLDERS: list = []  # the locks of this run's output folders, held until the process ends


def run_command(experiment: str, out: str, controller: str | None, timing: bool,
                settings: list[str] | None = None, jobs: int | None = None) -> int:
    """``cosim run``: check everything, then run the experiment(s); the exit status."""
    try:
        choose("experiment", experiment, (*EXPERIMENTS, "all"))
        if controller is not None:
            if experiment != "rc":
                raise BadInput("--controller swaps the controller of the rc loop; "
                               "use it with `cosim run rc`")
            choose("controller", controller, RC_CONTROLLERS)
        require_fmus()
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
    """Processes for ``cosim run all``: one per core this process may use, at most one per
    experiment. On two cores the longest (ccc) has one to itself while the other runs pid, then
    rc; a third process would share the cores until rc ends and leave one idle at the end."""
    return min(len(EXPERIMENTS), len(os.sched_getaffinity(0)))


def _stopped(finished: list[str], names: list[str]) -> str:
    left = [name for name in names if name not in finished]
    return (f"{SIGNALS.requested or 'interrupted'}; finished: {', '.join(finished) or 'none'}; "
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
            SIGNALS.requested = "terminated"
            print(f"cosim run: {_stopped(finished, names)}", file=sys.stderr)
        raise
    except (SimulationError, WiringError, OSError) as error:
        if SIGNALS.requested:  # Ctrl-C inside a Python FMU's code: an FMU error to the master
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
        if SIGNALS.requested:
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
    SIGNALS.install_termination()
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


