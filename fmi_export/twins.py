"""The build's proof that a native FMU still is its Python model: both run on the same inputs.

``compare`` drives the Python FMU and its native twin through fmpy side by side, from their start
values, for a short run: every Real input that has no declared range follows its start value plus
a sine of its own phase (an input with a range, such as a path code, keeps its start value), and
after every step every Real output of the two must agree to 1e-9 of the output's largest
magnitude over the run. The first disagreement is returned as one message naming the model, the
output, the time and the difference; a native twin that refuses what its Python model accepts,
or the reverse, is one too.
"""
from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

TOLERANCE = 1e-9  # of the output's largest magnitude over the run
STEP = 1e-3       # s, the package's communication step


def _slave(fmu: Path, folder: Path, name: str):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    description = read_model_description(str(fmu))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(fmu), str(folder / name)),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName=name)
    return slave, description


def _run(fmu: Path, folder: Path, name: str, steps: int, step: float):
    """The outputs after each step (a list of lists), or the FMI error as text."""
    from fmpy.fmi1 import FMICallException

    slave, description = _slave(fmu, folder, name)
    inputs = [v for v in description.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [v for v in description.modelVariables if v.causality == "output" and v.type == "Real"]
    excited = [(v.valueReference, float(v.start), i) for i, v in enumerate(inputs) if v.min is None and v.max is None]
    rows = []
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for k in range(steps):
            t = k * step
            for vr, start, phase in excited:
                slave.setReal([vr], [start + math.sin(2.0 * math.pi * t / 0.37 + phase)])
            slave.doStep(t, step)
            rows.append(slave.getReal([v.valueReference for v in outputs]))
    except FMICallException as error:
        return [v.name for v in outputs], rows, f"{error} after {len(rows)} steps"
    finally:
        slave.freeInstance()
    return [v.name for v in outputs], rows, None


def compare(model: str, python_fmu: Path, native_fmu: Path, duration: float, step: float = STEP) -> str | None:
    """None when the native FMU's outputs equal the Python FMU's over ``duration`` (s), else why not."""
    steps = round(duration / step)
    folder = Path(tempfile.mkdtemp(prefix="servo_fmu_twins_"))
    try:
        names, python_rows, python_error = _run(python_fmu, folder, "python", steps, step)
        _, native_rows, native_error = _run(native_fmu, folder, "native", steps, step)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    if python_error or native_error:
        if python_error and native_error and len(python_rows) == len(native_rows):
            return None  # both refuse the same step
        return (f"{model}: the Python FMU {'stopped: ' + python_error if python_error else 'ran'}, the native "
                f"one {'stopped: ' + native_error if native_error else 'ran'}")
    for column, name in enumerate(names):
        scale = max((abs(row[column]) for row in python_rows), default=0.0)
        for k, (theirs, ours) in enumerate(zip(python_rows, native_rows)):
            difference = abs(ours[column] - theirs[column])
            if not difference <= TOLERANCE * scale:
                return (f"{model}: the native FMU's {name} = {ours[column]!r} at t = {(k + 1) * step:g} s differs "
                        f"from the Python model's {theirs[column]!r} by {difference:.3g} (allowed: {TOLERANCE:g} of "
                        f"its largest magnitude {scale:.3g}); the C twin models/*.c no longer computes what the "
                        "Python model does: change both")
    return None
