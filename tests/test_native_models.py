"""The native (C) twins of the models in models/ against their Python models.

Each models/<model>.c is built with the layer's back end of native models (fmi_export/
table_model.c, with layer_services.c) and tests/native/stub_layer.c (layer_log only) and the
model_info.h generated from the built FMU's modelDescription into a shared library,
driven through ctypes exactly as the Python model class is driven (parameters set in
initialisation mode, inputs set and outputs read at each communication point, then a step), and
compared output for output at every point over each paper's run:

    000  20 s of the repetitive loop (reference, controller, plant; LQ on the same signals)
    001  the shaped move and its settling (reference, PID with feedforward, benchmark plant)
    002  the circle (contour reference, cross-coupled controller, both axes)

What the Python models compute with scipy at initialisation (matrix exponentials, the alpha_i
roots, the shaped input's coefficients and move time) is checked against scipy directly.
"""
from __future__ import annotations

import ctypes
import importlib
import math
import re
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

import fmi_export

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
STUB = ROOT / "tests" / "native" / "stub_layer.c"
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-ffp-contract=off"]
H = 1e-3

# FMU name -> (C sources beside the Python model, Python module, class)
MODELS_C = {
    "TwoMassPlant": (["two_mass_plant.c"], "two_mass_plant"),
    "ServoAxis": (["servo_axis.c"], "servo_axis"),
    "LQController": (["lq_controller.c"], "lq_controller"),
    "RepetitiveController": (["repetitive_controller.c"], "repetitive_controller"),
    "PIDController": (["pid_controller.c", "pid_law.c"], "pid_controller"),
    "CrossCoupledController": (["cross_coupled_controller.c", "pid_law.c"], "cross_coupled_controller"),
    "PeriodicReference": (["periodic_reference.c"], "periodic_reference"),
    "ContourReference": (["contour_reference.c"], "contour_reference"),
    "ShapedReference": (["shaped_reference.c"], "shaped_reference"),
}


def sources(name: str) -> list[Path]:
    layer = ROOT / "fmi_export"
    return ([MODELS / source for source in MODELS_C[name][0]]
            + [MODELS / "native_math.c", layer / "table_model.c", layer / "layer_services.c"])


class StateBuffer(ctypes.Structure):
    _fields_ = [("data", ctypes.POINTER(ctypes.c_ubyte)), ("size", ctypes.c_size_t),
                ("capacity", ctypes.c_size_t)]


class Native:
    """One instance of a native model, driven through the back-end interface of fmu_layer.h."""

    _TYPES = {"Real": (ctypes.c_double, 0), "Integer": (ctypes.c_int, 1), "Boolean": (ctypes.c_int, 2)}  # VariableType

    def __init__(self, library: ctypes.CDLL, variables: dict):
        self.lib, self.variables = library, variables
        self.handle = ctypes.c_void_p()
        assert library.model_instantiate(None, b"", ctypes.byref(self.handle)) == 1, self.log()

    def __del__(self):
        if self.handle:
            self.lib.model_free(self.handle)

    def log(self) -> str:
        return self.lib.stub_take_log().decode()

    def _call(self, verb: str, name: str, value=None):
        variable = self.variables[name]
        c_type, type_code = self._TYPES[variable.type]
        vr = (ctypes.c_uint * 1)(variable.valueReference)
        buffer = (c_type * 1)() if value is None else (c_type * 1)(value)
        status = getattr(self.lib, f"model_{verb}")(self.handle, type_code, vr, ctypes.c_size_t(1), buffer)
        return status, buffer[0]

    def set(self, **values) -> None:
        for name, value in values.items():
            status, _ = self._call("set", name, value)
            assert status == 1, f"setting {name}: {self.log()}"

    def get(self, name: str) -> float:
        status, value = self._call("get", name)
        assert status == 1, f"getting {name}: {self.log()}"
        return value

    def try_get(self, name: str) -> tuple[int, float]:
        return self._call("get", name)

    def setup(self, start_time: float) -> None:
        assert self.lib.model_setup_experiment(self.handle, ctypes.c_double(start_time)) == 1

    def enter(self) -> int:
        return self.lib.model_enter_initialization(self.handle)

    def exit(self) -> int:
        return self.lib.model_exit_initialization(self.handle)

    def step(self, time: float, h: float) -> int:
        return self.lib.model_do_step(self.handle, ctypes.c_double(time), ctypes.c_double(h))

    def save(self) -> bytes:
        buffer = StateBuffer()
        assert self.lib.model_save_state(self.handle, ctypes.byref(buffer)) == 1, self.log()
        data = ctypes.string_at(buffer.data, buffer.size)
        self.lib.stub_free_state(ctypes.byref(buffer))
        return data

    def load(self, data: bytes, time: float = 0.0) -> int:
        return self.lib.model_load_state(self.handle, data, ctypes.c_size_t(len(data)), ctypes.c_double(time))


@pytest.fixture(scope="session")
def native(fmu_dir, tmp_path_factory):
    """native(name) -> a new Native instance of that model; each library is built once."""
    build = tmp_path_factory.mktemp("native")
    libraries = {}

    def make(name: str) -> Native:
        if name not in libraries:
            fmu = fmu_dir / f"{name}.fmu"
            folder = build / name
            folder.mkdir()
            with zipfile.ZipFile(fmu) as archive:
                header = fmi_export.variable_table_header(archive.read("modelDescription.xml"), native=True)
            (folder / "model_info.h").write_text(header)
            library = folder / f"lib{name}.so"
            command = [shutil.which("gcc") or "cc", *CFLAGS, "-shared", "-fPIC", "-I", str(folder),
                       "-I", str(ROOT / "fmi_export"), "-I", str(MODELS), *map(str, sources(name)),
                       str(STUB), "-o", str(library), "-lm"]
            result = subprocess.run(command, capture_output=True, text=True)
            assert result.returncode == 0, result.stderr
            lib = ctypes.CDLL(str(library))
            lib.stub_take_log.restype = ctypes.c_char_p
            lib.model_free.restype = None
            libraries[name] = (lib, {v.name: v for v in read_model_description(str(fmu)).modelVariables})
        return Native(*libraries[name])

    return make


def python_model(name: str):
    module = importlib.import_module(MODELS_C[name][1])
    return getattr(module, name)(instance_name=name)


class Twins:
    """A native model and its Python model, driven alike; outputs compared at every point."""

    def __init__(self, native, name: str, parameters: dict, start_time: float = 0.0,
                 before_initialisation: bool = False):
        """parameters are set in initialisation mode, each followed by a comparison (each set
        re-derives), or with before_initialisation before it, as some hosts set start values."""
        self.c, self.py = native(name), python_model(name)
        self.outputs = [v.name for v in self.c.variables.values()
                        if v.causality == "output" and v.type == "Real"]
        self._output_vrs = (ctypes.c_uint * len(self.outputs))(
            *(self.c.variables[name].valueReference for name in self.outputs))
        self._output_values = (ctypes.c_double * len(self.outputs))()
        self._getters = [self.py.vars[vr].getter for vr in self._output_vrs]
        self.worst = {name: 0.0 for name in self.outputs}
        self.c.setup(start_time)
        self.py.setup_experiment(start_time, None, None)
        setters = {v.name: v.setter for v in self.py.vars.values()}
        if before_initialisation:
            for key, value in parameters.items():
                self.c.set(**{key: value})
                setters[key](value)
        assert self.c.enter() == 1, self.c.log()
        self.py.enter_initialization_mode()
        self.compare()
        if not before_initialisation:
            for key, value in parameters.items():
                self.c.set(**{key: value})
                setters[key](value)
                self.compare()
        assert self.c.exit() == 1, self.c.log()
        self.py.exit_initialization_mode()

    def set_inputs(self, **values) -> None:
        vrs = (ctypes.c_uint * len(values))(*(self.c.variables[k].valueReference for k in values))
        numbers = (ctypes.c_double * len(values))(*values.values())
        assert self.c.lib.model_set(self.c.handle, 0, vrs, ctypes.c_size_t(len(values)), numbers) == 1
        for key, value in values.items():
            setattr(self.py, key, value)

    def compare(self) -> dict:
        """Both twins' outputs now, as the Python twin gives them; records the largest
        difference of each (relative where the value exceeds 1)."""
        assert self.c.lib.model_get(self.c.handle, 0, self._output_vrs, ctypes.c_size_t(len(self.outputs)),
                                    self._output_values) == 1, self.c.log()
        values = {}
        for name, ours, getter in zip(self.outputs, self._output_values, self._getters):
            theirs = float(getter())
            difference = abs(ours - theirs) / max(1.0, abs(theirs))
            if difference > self.worst[name]:
                self.worst[name] = difference
            values[name] = theirs
        return values

    def step(self, time: float, h: float = H) -> None:
        assert self.c.step(time, h) == 1, self.c.log()
        assert self.py.do_step(time, h)

    def assert_equal(self, tolerance: float = 1e-12) -> None:
        worst = max(self.worst.values())
        print(f"{type(self.py).__name__}: largest differences {self.worst}")
        assert worst <= tolerance, f"largest differences: {self.worst}"




# --- paper 000 --------------------------------------------------------------------------------

def test_paper000_repetitive_loop_twins_agree_over_20_s(native):
    """The rc loop run on the Python models for 20 s; each native twin fed the same inputs."""
    ref = Twins(native, "PeriodicReference", {"L": 2.0})
    ctrl = Twins(native, "RepetitiveController", {"N": 2000, "c2": 1000.0})
    plant = Twins(native, "TwoMassPlant", {"m1": 2.5, "k3": 784.0})
    lq = Twins(native, "LQController", {})   # the LQ law on the rc loop's signals
    for k in range(20001):
        r = ref.compare()["r"]
        state = plant.compare()
        ctrl.set_inputs(r=r, y=state["x1"])
        u = ctrl.compare()["u"]
        plant.set_inputs(u=u)
        plant.compare()
        lq.set_inputs(r=r, x1=state["x1"], v1=state["v1"], x2=state["x2"], v2=state["v2"])
        lq.compare()
        for model in (ref, ctrl, plant, lq):
            model.step(k * H)
    for model in (ref, ctrl, plant, lq):
        model.assert_equal()


# --- paper 002 --------------------------------------------------------------------------------

AXIS_Y = {"n": 488.3, "m": 534.5}


@pytest.mark.parametrize("path, duration", [(2, 2 * math.pi), (0, 0.4),
                                            pytest.param(1, 2 * math.pi, marks=pytest.mark.slow)])
def test_paper002_contour_loop_twins_agree(native, path, duration):
    """The true circle (R = 50 mm at 3 m/min, one lap, 6.28 s; eq. 9), the 45 deg tuning line
    and the 1024-gon (eq. 8) through the cross-coupled controller on both axes, run on the
    Python models; each native twin fed the same inputs."""
    ref = Twins(native, "ContourReference", {"path": path})
    ctrl = Twins(native, "CrossCoupledController", {})
    x, y = Twins(native, "ServoAxis", {}), Twins(native, "ServoAxis", AXIS_Y, before_initialisation=True)
    # the uncoupled loop's axis PIDs (Table 3, initial gains; filtered D) on the same signals
    pid_x = Twins(native, "PIDController", {"Kp": 140.0, "Ki": 0.1, "Kd": 0.1, "tau": 0.01})
    pid_y = Twins(native, "PIDController", {"Kp": 130.0, "Ki": 0.1, "Kd": 0.1, "tau": 0.01})
    steps = math.ceil(duration / H) + 100
    for k in range(steps):
        command = ref.compare()
        xp, yp = x.compare()["p"], y.compare()["p"]
        ctrl.set_inputs(xc=command["xc"], yc=command["yc"], xp=xp, yp=yp,
                        **{name: command[name] for name in ("path_type", "theta", "R", "xc0", "yc0")})
        u = ctrl.compare()
        x.set_inputs(u=u["ux"])
        y.set_inputs(u=u["uy"])
        pid_x.set_inputs(r=command["xc"], y=xp)
        pid_y.set_inputs(r=command["yc"], y=yp)
        pid_x.compare(), pid_y.compare()
        for model in (ref, ctrl, x, y, pid_x, pid_y):
            model.step(k * H)
    if path != 0:     # back at the start after one lap
        assert command["xc"] == pytest.approx(0.0, abs=1e-9) and command["yc"] == pytest.approx(0.0, abs=1e-9)
    for model in (ref, ctrl, x, y, pid_x, pid_y):
        model.assert_equal()


@pytest.mark.parametrize("path, parameters", [
    (0, {"angle": 30.0, "length": 20.0}), (1, {"sides": 1024}), (1, {"sides": 7, "radius": 3.0}),
    (3, {"length": 10.0, "feedrate": 6.0})])
def test_contour_paths_twins_agree(native, path, parameters):
    """Every straight path over its whole length and past its end, from a start time of 0.5 s."""
    ref = Twins(native, "ContourReference", {"path": path, **parameters}, start_time=0.5,
                before_initialisation=path == 3)
    for k in range(7000):
        ref.compare()
        ref.step(0.5 + k * H)
    ref.assert_equal()


@pytest.mark.parametrize("name, parameters, start_time", [
    ("PeriodicReference", {"L": 1.5, "amplitude": 0.2}, 0.3),
    ("ShapedReference", {"x_f": 0.02, "F_peak": 0.5, "mass": 1.0}, -0.25),   # before the move, then a short one
    ("ShapedReference", {"shaped": False, "x_f": 0.02, "F_peak": 0.5, "mass": 1.0}, -0.25)])
def test_references_from_a_start_time_twins_agree(native, name, parameters, start_time):
    """A reference published from initialisation on at the start time, then at each step's end."""
    ref = Twins(native, name, parameters, start_time=start_time, before_initialisation=True)
    for k in range(2000):
        ref.compare()
        ref.step(start_time + k * H)
    ref.assert_equal()


def test_shaped_reference_twins_agree_when_steps_differ_in_the_last_bits(native):
    """Steps to start + n h, as fmpy takes them: each step size next - now differs from h in the
    last bits, and the Python twin keeps its block's grid for spacings within 1e-9 of it."""
    ref = Twins(native, "ShapedReference", {}, start_time=0.5)
    time = 0.5
    for k in range(3000):
        ref.compare()
        following = 0.5 + (k + 1) * H
        ref.step(time, following - time)
        time = following
    ref.assert_equal()


def test_bang_bang_jump_is_taken_at_the_grid_point(native):
    """Step sizes 1e-10 short of h, inside the 1e-9 the Python twin tolerates: it answers each
    time with its grid point's value, so at the grid point 0.2 s, where the force of a 0.4 s move
    jumps, it gives the second half's -F_peak; so must the native twin (origin + h index with
    this step's h would land 2e-11 s early, on +F_peak)."""
    ref = Twins(native, "ShapedReference", {"shaped": False, "x_f": 0.02, "F_peak": 0.5, "mass": 1.0})
    for k in range(450):
        ref.compare()
        ref.step(k * H, H * (1 - 1e-10))
    ref.assert_equal()


def test_cross_coupled_controller_refuses_what_python_refuses(native):
    c, py = native("CrossCoupledController"), python_model("CrossCoupledController")
    for model in (c,):
        assert model.enter() == 1 and model.exit() == 1
    py.enter_initialization_mode()
    py.exit_initialization_mode()
    for inputs, message in [({"path_type": 0.5}, "path_type = 0.5 is not a path code; allowed: 0 (line), 1 (circle)"),
                            ({"path_type": 1.0, "R": 0.0}, "R = 0 mm on a circular path; allowed: (0, inf] mm")]:
        c.set(**inputs)
        for key, value in inputs.items():
            setattr(py, key, value)
        for name in ("ux", "uy", "eps", "eps_exact", "ex", "ey"):   # no output of a law it cannot apply
            status, _ = c.try_get(name)
            assert status == 0 and message in c.log()
            with pytest.raises(ValueError, match=re.escape(message)):
                getattr(py, f"_get_{name}")()
        assert c.step(0.0, H) == 0 and message in c.log()
        with pytest.raises(ValueError, match=re.escape(message)):
            py.do_step(0.0, H)


@pytest.mark.parametrize("name", ["PIDController", "CrossCoupledController"])
def test_pid_controllers_refuse_a_step_other_than_the_sample_time(native, name):
    c, py = native(name), python_model(name)
    c.enter(), c.exit()
    py.enter_initialization_mode(), py.exit_initialization_mode()
    message = ("communication step 0.002 s differs from sample_time = 0.001 s, the step the "
               "controller is discretised at; set sample_time to the communication step")
    assert c.step(0.0, 2e-3) == 0 and message in c.log()
    with pytest.raises(ValueError, match=re.escape(message)):
        py.do_step(0.0, 2e-3)
    assert c.step(0.0, 1e-3 * (1 + 1e-10)) == 1   # within the Python model's 1e-9 tolerance


# --- paper 001 --------------------------------------------------------------------------------

BENCHMARK_PLANT = {"m1": 1.0, "m2": 1.0, "k1": 0.0, "k2": 1.0, "k3": 0.0, "M": 1.0}
BENCHMARK_PID = {"Kp": 3.76, "Ki": 1.50, "Kd": 4.70, "tau": 0.0}   # Gc = (4.70 s^2 + 3.76 s + 1.50)/s


@pytest.mark.parametrize("shaped", [True, pytest.param(False, marks=pytest.mark.slow)])
def test_paper001_shaped_move_twins_agree(native, shaped):
    """The benchmark move (x_f = 10 m, F_peak = 0.05 N, shaped: 50.5 s; bang-bang: 40 s) and 5 s
    of settling, on the Python models; each native twin fed the same inputs."""
    ref = Twins(native, "ShapedReference", {"shaped": shaped})
    ctrl = Twins(native, "PIDController", BENCHMARK_PID)
    plant = Twins(native, "TwoMassPlant", BENCHMARK_PLANT)
    move_time = ref.compare()["move_time"]
    for k in range(int(move_time / H) + 5000):
        reference = ref.compare()
        x1 = plant.compare()["x1"]
        ctrl.set_inputs(r=reference["r"], y=x1, uff=reference["F_ref"])
        plant.set_inputs(u=ctrl.compare()["u"])
        plant.compare()
        for model in (ref, ctrl, plant):
            model.step(k * H)
    assert reference["r"] == 10.0 and abs(x1 - 10.0) < 0.05
    for model in (ref, ctrl, plant):
        model.assert_equal()


def shaped_design(native, **values):
    """(alphas, coefficients, move time) of the native design for ShapedReference parameters."""
    lib = native("ShapedReference").lib
    alphas, coefficients = (ctypes.c_double * 200)(), (ctypes.c_double * 200)()
    move_time = ctypes.c_double()
    status = lib.shaped_design(None, values["n_terms"], values["n"],
                               *(ctypes.c_double(values[k]) for k in ("omega_0", "gamma", "rho", "x_f", "F_peak", "mass")),
                               alphas, coefficients, ctypes.byref(move_time))
    assert status == 1, lib.stub_take_log().decode()
    count = values["n_terms"]
    return np.array(alphas[:count]), np.array(coefficients[:count]), move_time.value


@pytest.mark.parametrize("parameters", [
    {}, {"n": 1, "gamma": 30.0}, pytest.param({"n_terms": 20, "rho": 1.0}, marks=pytest.mark.slow),
    pytest.param({"omega_0": 3.0, "x_f": 0.5, "F_peak": 2.0, "mass": 0.3}, marks=pytest.mark.slow)])
def test_shaped_design_equals_scipys(native, parameters):
    """alpha_i (tan x = x), the move time and the least-squares coefficients against
    shaped_input (numpy and scipy) to 1e-13.

    The coefficients are compared at the native move time: they change 13 times faster than
    the move time (relative), so the 1e-14 by which scipy's SVD least squares (gelsd) and the
    native Householder QR differ, moving the move time by 1e-14, moves them by 2e-13 at the
    respective move times; the outputs are compared end to end by the paper-001 test."""
    import shaped_input

    values = {"n_terms": 10, "n": 11, "omega_0": 1.0, "gamma": 10.0, "rho": 100.0, "x_f": 10.0,
              "F_peak": 0.05, "mass": 2.0, **parameters}
    alphas, coefficients, move_time = shaped_design(native, **values)
    reference = shaped_input.shaped_input(values["omega_0"], values["gamma"], values["n"], values["x_f"],
                                          values["F_peak"], values["mass"], n_terms=values["n_terms"],
                                          rho=values["rho"])
    at_native_time = shaped_input.shape_coefficients(reference.alphas, reference.band * move_time, values["rho"])
    at_native_time = values["F_peak"] * at_native_time / shaped_input._peak_abs(reference.alphas, at_native_time)
    differences = (np.max(np.abs(alphas / reference.alphas - 1)), abs(move_time / reference.move_time - 1),
                   np.max(np.abs(coefficients - at_native_time)) / np.max(np.abs(at_native_time)),
                   np.max(np.abs(coefficients - reference.coefficients)) / np.max(np.abs(at_native_time)))
    print(f"{parameters}: alphas {differences[0]:.2g}, move time {differences[1]:.2g}, coefficients "
          f"{differences[2]:.2g} (at scipy's move time: {differences[3]:.2g})")
    assert differences[0] <= 1e-13
    assert differences[1] <= 1e-13
    assert differences[2] <= 1e-13


# --- what the Python models take from scipy.linalg.expm ----------------------------------------

def native_expm(lib, matrix: np.ndarray) -> np.ndarray:
    matrix = np.ascontiguousarray(matrix, dtype=float)
    result = np.empty_like(matrix)
    assert lib.expm_matrix(matrix.shape[0], matrix.ctypes.data_as(ctypes.c_void_p),
                           result.ctypes.data_as(ctypes.c_void_p)) == 1
    return result


def native_zoh(lib, a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
    ad, bd = np.empty_like(a), np.empty_like(b)
    pointer = lambda array: array.ctypes.data_as(ctypes.c_void_p)
    assert lib.zoh_discretise(a.shape[0], pointer(a), pointer(b), ctypes.c_double(h), pointer(ad), pointer(bd)) == 1
    return ad, bd


def relative_difference(ours: np.ndarray, theirs: np.ndarray) -> float:
    return float(np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs)))


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2, 0.1, 1.0])
def test_step_matrices_equal_scipys(native, h):
    """The plants' ZOH step matrices (papers 000 and 001, the x-y axes) against scipy to 1e-13."""
    from servo_axis import axis_matrices, axis_step_matrices
    from two_mass_plant import plant_matrices, zoh_step_matrices

    lib = native("TwoMassPlant").lib
    for parameters in [(2.5, 2.3449, 196.0, 196.0, 784.0, 0.0, 0.0, 0.0, 5.59),   # paper 000
                       (1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),             # paper 001
                       (2.0, 0.8, 150.0, 60.0, 500.0, 3.0, 0.5, 1.5, 4.0)]:       # damped
        a, b = plant_matrices(*parameters)
        for ours, theirs in zip(native_zoh(lib, a, b, h), zoh_step_matrices(a, b, h)):
            assert relative_difference(ours, theirs) <= 1e-13, (parameters, h)
    for n, m in [(613.4, 701.0), (488.3, 534.5), (613.4, 0.0)]:    # upper triangular
        a, b = axis_matrices(n, m)
        for ours, theirs in zip(native_zoh(lib, a, b, h), axis_step_matrices(n, m, h)):
            assert relative_difference(ours, theirs) <= 1e-13, (n, m, h)


@pytest.mark.parametrize("norm", [0.01, 0.2, 0.9, 2.0, 4.5, 20.0, 300.0])
@pytest.mark.parametrize("shape", ["full", "upper", "lower"])
def test_expm_equals_scipys_for_every_pade_order(native, norm, shape):
    """Random 5x5 matrices whose 1-norms pick each Pade order (3 ... 13) and scaling, full and
    triangular (scipy recomputes a triangular matrix's diagonals while squaring)."""
    from scipy.linalg import expm

    lib = native("TwoMassPlant").lib
    matrix = np.random.default_rng(int(norm * 100)).standard_normal((5, 5))
    matrix = {"full": matrix, "upper": np.triu(matrix), "lower": np.tril(matrix)}[shape]
    matrix *= norm / np.abs(matrix).sum(axis=0).max()
    assert relative_difference(native_expm(lib, matrix), expm(matrix)) <= 1e-13


# --- saved states -------------------------------------------------------------------------------

def synthetic_inputs(k: int) -> dict:
    """Smooth inputs of every model at sample k (path inputs on a circle of R = 50 mm)."""
    wave = math.sin(0.01 * k)
    return {"u": 2.0 * wave, "r": wave, "y": 0.9 * wave, "uff": 0.1 * wave, "x1": 0.8 * wave,
            "v1": math.cos(0.01 * k), "x2": 0.7 * wave, "v2": 0.5 * wave,
            "xc": 50.0 * wave, "yc": 50.0 - 50.0 * math.cos(0.01 * k), "xp": 49.9 * wave,
            "yp": 50.0 - 49.9 * math.cos(0.01 * k), "path_type": 1.0, "theta": 0.01 * k, "R": 50.0,
            "xc0": 0.0, "yc0": 50.0}


def payload_size(name: str, parameters: dict) -> int:
    """The payload fmu_glue.py and table_model.c describe, from the Python model's declarations:
    flags and start time, each input and parameter, each State's count and values."""
    model = getattr(importlib.import_module(MODELS_C[name][1]), name)
    values = {var.name: parameters.get(var.name, var.start) for var in model.variables}
    saved = sum(not var.is_output for var in model.variables)
    state = sum(8 + 8 * (1 if item.size is None else item.size if isinstance(item.size, int) else values[item.size])
                for item in model.state)
    return 16 + 8 * saved + state


class Driven:
    """A native model alone, stepped with synthetic inputs; its outputs recorded."""

    def __init__(self, native, name: str):
        self.model = native(name)
        self.inputs = [v.name for v in self.model.variables.values() if v.causality == "input"]
        self.outputs = [v.name for v in self.model.variables.values() if v.causality == "output"]
        assert self.model.enter() == 1 and self.model.exit() == 1, self.model.log()

    def run(self, first: int, count: int) -> list:
        record = []
        for k in range(first, first + count):
            inputs = synthetic_inputs(k)
            self.model.set(**{name: inputs[name] for name in self.inputs})
            record.append([self.model.get(name) for name in self.outputs])
            assert self.model.step(k * H, H) == 1, self.model.log()
        return record

    def now(self) -> list:
        return [self.model.get(name) for name in self.outputs + self.inputs]


@pytest.mark.parametrize("name", sorted(MODELS_C))
def test_saved_state_continues_exactly(native, name):
    driven = Driven(native, name)
    start = 2300 if name == "RepetitiveController" else 100   # past the delay line's first period
    driven.run(0, start)
    state = driven.model.save()
    assert len(state) == payload_size(name, {})
    first = driven.run(start, 300)
    assert driven.model.load(state, start * H) == 1, driven.model.log()
    assert driven.run(start, 300) == first    # bit for bit


@pytest.mark.parametrize("name", sorted(MODELS_C))
def test_load_refuses_a_payload_of_the_wrong_size_and_keeps_the_model(native, name):
    driven = Driven(native, name)
    driven.run(0, 50)
    state, before = driven.model.save(), driven.now()
    driven.model.log()
    for wrong, message in ((state[:-1], f"its {len(state) - 1} bytes end before its last value"),
                           (state + b"\0", "1 bytes follow its last value"), (b"", "its 0 bytes end before")):
        assert driven.model.load(wrong, 50 * H) == 0
        assert f"{name} state: {message}" in driven.model.log()
    assert driven.now() == before


@pytest.mark.parametrize("name", sorted(MODELS_C))
def test_load_refuses_a_value_no_model_has(native, name):
    driven = Driven(native, name)
    driven.run(0, 50)
    state, before = driven.model.save(), driven.now()
    driven.model.log()
    corrupt = bytearray(state)
    corrupt[8:16] = struct.pack("<d", math.nan)    # the start time, after the flags
    assert driven.model.load(bytes(corrupt), 50 * H) == 0 and "its start time is not finite" in driven.model.log()
    first = next(v for v in driven.model.variables.values() if v.causality in ("input", "parameter"))
    corrupt = bytearray(state)
    corrupt[16:24] = struct.pack("<d", math.inf) if first.type == "Real" else struct.pack("<q", 1 << 40)
    assert driven.model.load(bytes(corrupt), 50 * H) == 0 and f"state: {first.name} = " in driven.model.log()
    assert driven.now() == before


def test_repetitive_state_refuses_a_head_outside_the_delay_line(native):
    driven = Driven(native, "RepetitiveController")
    driven.run(0, 2300)
    state, before = driven.model.save(), driven.now()
    at = payload_size("RepetitiveController", {}) - 8 * 5    # head's value: before filter_output and last_error, each counted
    head = struct.unpack_from("<q", state, at)[0]
    assert head == 2300 % 2000
    for wrong in (2000, -1):
        corrupt = bytearray(state)
        struct.pack_into("<q", corrupt, at, wrong)
        assert driven.model.load(bytes(corrupt), 2.3) == 0
        assert f"head = {wrong} is outside [0, 2000), the indices of delay_line" in driven.model.log()
    assert driven.now() == before


def test_saved_state_is_little_endian_numbers_in_the_documented_order(native):
    driven = Driven(native, "PIDController")
    driven.run(0, 10)
    state = driven.model.save()
    flags, start_time, r, y, uff = struct.unpack_from("<Qd3d", state)
    assert (flags, start_time) == (1 | 4, 0.0)   # derived, initialised
    assert (r, y, uff) == (driven.model.get("r"), driven.model.get("y"), driven.model.get("uff"))
    assert struct.unpack_from("<5d", state, 40) == tuple(driven.model.get(name)
                                                         for name in ("Kp", "Ki", "Kd", "tau", "sample_time"))
    count, integral, derivative, last_error = struct.unpack_from("<Q3d", state, 80)
    assert count == 3 and last_error == driven.model.get("e")   # e(k-1) = r - y, the inputs unchanged since


# --- portability --------------------------------------------------------------------------------

@pytest.mark.skipif(shutil.which("x86_64-w64-mingw32-gcc") is None, reason="mingw-w64 not installed")
def test_native_sources_compile_for_win64(fmu_dir, tmp_path):
    """Every native source, each model with its own model_info.h, by Debian's mingw-w64 cross
    compiler with the same warnings-as-errors C99 flags."""
    shared = {str(MODELS / "native_math.c"), str(MODELS / "pid_law.c"), str(ROOT / "fmi_export" / "layer_services.c")}
    for name in sorted(MODELS_C):
        folder = tmp_path / name
        folder.mkdir()
        with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as archive:
            (folder / "model_info.h").write_text(fmi_export.variable_table_header(archive.read("modelDescription.xml"),
                                                                                  native=True))
        own = [source for source in map(str, sources(name)) if source not in shared]
        if name == "CrossCoupledController":
            own += sorted(shared)       # the shared files once, with one model's headers
        result = subprocess.run(["x86_64-w64-mingw32-gcc", *CFLAGS, "-c", "-I", str(folder),
                                 "-I", str(ROOT / "fmi_export"), "-I", str(MODELS), *own],
                                cwd=folder, capture_output=True, text=True)
        assert result.returncode == 0, f"{name}: {result.stderr}"


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
@pytest.mark.parametrize("name", sorted(MODELS_C))
def test_native_model_is_clean_under_valgrind(fmu_dir, tmp_path, name):
    """A C host of the model alone (tests/native/drive_model.c): no invalid access, no leak."""
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as archive:
        (tmp_path / "model_info.h").write_text(fmi_export.variable_table_header(archive.read("modelDescription.xml"),
                                                                                native=True))
    program = tmp_path / "drive"
    result = subprocess.run([shutil.which("gcc") or "cc", *CFLAGS, "-g", "-I", str(tmp_path),
                             "-I", str(ROOT / "fmi_export"), "-I", str(MODELS), *map(str, sources(name)),
                             str(STUB), str(ROOT / "tests" / "native" / "drive_model.c"), "-o", str(program), "-lm"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    run = subprocess.run(["valgrind", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=all",
                          str(program)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
