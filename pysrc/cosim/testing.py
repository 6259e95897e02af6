"""Co-simulation tests in a few lines: run a system (or an .ssp archive), measure, assert.

    from cosim.loops.contour import ccc_loop, path_duration
    from cosim.master import on_grid
    from cosim.testing import assert_below, max_contour_error, replace_fmu, run

    def test_my_controller_keeps_the_circle_within_10_um():
        system = replace_fmu(ccc_loop({}, path="circle"), "ctrl", "build/MyController.fmu")
        result = run(system, stop_time=on_grid(path_duration("circle")))
        assert_below(max_contour_error(result, after=0.1), 0.010, "circle contour error", "mm")

Plain functions, so they serve pytest, unittest and scripts alike (pytest is not needed); a
failed check is an AssertionError whose message names the quantity, its value, the limit and
the unit.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .loops.contour import contour_error, radial_error
from .master import Result, simulate
from .ssp import load_ssp
from .system import Component, System


def run(system: System | str | Path, stop_time: float, start_time: float = 0.0) -> Result:
    """``simulate`` a System, or the system of an .ssp archive (read with ``load_ssp``), from
    start_time to stop_time (s), recording every output."""
    if isinstance(system, (str, Path)):
        system = load_ssp(system)
    return simulate(system, stop_time, start_time)


def replace_fmu(system: System, name: str, fmu: str | Path, **parameters) -> System:
    """The system with component ``name`` run by the FMU file ``fmu`` instead, with these
    parameter values over its start values, keeping the replaced one's rate. It is wired by its
    variables' names from what the loop offers that place (``System.replace``): a controller of
    the same loop needs no connections; one with inputs the loop cannot feed is a WiringError
    listing them."""
    path = Path(fmu)
    if not path.is_file():
        # said here, with the path it was looked for at, as a FileNotFoundError a test expects
        raise FileNotFoundError(f"replace_fmu: the FMU file {fmu} does not exist "
                                f"(looked at {path.resolve()})")
    rate = system.components[name].rate if name in system.components else 1
    return system.replace(name, Component(path, parameters, rate))


def _window(result: Result, signal: str | np.ndarray, after: float) -> np.ndarray:
    values = result[signal] if isinstance(signal, str) else np.asarray(signal)
    if values.shape != result.time.shape:
        raise ValueError(f"signal has shape {values.shape}; the run has {result.time.shape} samples")
    kept = values[result.time >= after]
    if kept.size == 0:
        raise ValueError(f"after = {after} s leaves no samples: the run ends at {result.time[-1]:g} s")
    return kept


def peak(result: Result, signal: str | np.ndarray, after: float = 0.0) -> float:
    """max |signal| from t = after (s) on; signal: a recorded name (``"ctrl.e"``) or an array of
    one value per sample (``result["ref.r"] - result["plant.x1"]``), in its own unit."""
    return float(np.max(np.abs(_window(result, signal, after))))


def rms(result: Result, signal: str | np.ndarray, after: float = 0.0) -> float:
    """Root mean square of signal from t = after (s) on; signal as for ``peak``."""
    return float(np.sqrt(np.mean(_window(result, signal, after) ** 2)))


def max_contour_error(result: Result, after: float = 0.0) -> float:
    """Largest contour error (mm) of a contour-loop run (ContourReference ``ref``, axes ``x``,
    ``y``) from t = after (s) on: on a circular path (polygon or circle, ``ref.R`` > 0) the
    distance from the centre minus R (eq. 2), else the distance from the commanded segment's
    line (eq. 1)."""
    circular = bool(np.all(result["ref.R"] > 0))
    return peak(result, radial_error(result) if circular else contour_error(result), after)


def assert_below(value: float, limit: float, what: str, unit: str = "") -> None:
    """Raise AssertionError unless value < limit (a NaN value fails), saying by how much."""
    if value < limit:
        return
    unit = f" {unit}" if unit else ""
    excess = (f" ({100 * (value - limit) / abs(limit):.0f} % over)"
              if math.isfinite(value) and limit != 0 else "")
    raise AssertionError(f"{what} = {value:.4g}{unit}, not below the limit {limit:.4g}{unit}{excess}")
