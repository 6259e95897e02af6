"""FMU unit tests: the models' plain functions without FMI, then each FMU alone through fmpy."""
from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import control as ct
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from scipy.signal import lfilter

from lq_controller import lq_law
from periodic_reference import periodic_reference
from repetitive_controller import RepetitiveLaw
from two_mass_plant import limit_input, plant_matrices, zoh_step_matrices

FMUS = ["TwoMassPlant", "RepetitiveController", "LQController", "PeriodicReference", "ServoAxis",
        "PIDController", "CrossCoupledController", "ContourReference", "ShapedReference"]
TABLE1 = dict(m1=2.5, m2=2.3449, k1=196.0, k2=196.0, k3=784.0, c1=0.0, c2=0.0, c3=0.0, M=5.59)


def test_zoh_step_equals_python_control_c2d():
    A, B = plant_matrices(**{**TABLE1, "c2": 3.0})
    Ad, Bd = zoh_step_matrices(A, B, 1e-3)
    reference = ct.c2d(ct.ss(A, B.reshape(4, 1), np.eye(4), 0), 1e-3, method="zoh")
    np.testing.assert_allclose(Ad, reference.A, rtol=0, atol=1e-13)
    np.testing.assert_allclose(Bd, reference.B[:, 0], rtol=0, atol=1e-13)


def test_zoh_step_is_exact_for_the_free_rigid_body_mode():
    # k1 = k3 = 0: the momentum m1 v1 + m2 v2 grows by exactly M u h per step, and the centre of
    # mass moves as a double integrator: x_c(h) = M u h^2 / (2 (m1 + m2)).
    params = dict(m1=1.0, m2=1.0, k1=0.0, k2=1.0, k3=0.0, c1=0.0, c2=0.0, c3=0.0, M=1.0)
    A, B = plant_matrices(**params)
    h, u = 0.05, 0.7
    Ad, Bd = zoh_step_matrices(A, B, h)
    x = np.zeros(4)
    for k in range(1, 201):
        x = Ad @ x + Bd * u
        assert x[1] + x[3] == pytest.approx(u * k * h, abs=1e-12)
        assert (x[0] + x[2]) / 2 == pytest.approx(u * (k * h) ** 2 / 4, rel=1e-10)


def test_input_limit_clips_only_when_enabled():
    assert limit_input(7.0, True, 5.0) == 5.0
    assert limit_input(-7.0, True, 5.0) == -5.0
    assert limit_input(7.0, False, 5.0) == 7.0


def test_repetitive_law_equals_its_transfer_function():
    # u/e = C1 + z^-N (q + C2) / (1 - q z^-N) with q = g z^-1 / (1 - p z^-1), in powers of z^-1.
    b0, b1, g, p, c2, N = 2.0, -1.5, 0.3, 0.6, 0.7, 5
    law = RepetitiveLaw(b0, b1, g, p, c2, N)
    rng = np.random.default_rng(1)
    error = rng.normal(size=300)
    u = []
    for e in error:
        u.append(law.output(e))
        law.advance(e)
    # (q + C2) = (g z^-1 + c2 (1 - p z^-1)) / (1 - p z^-1); 1 - q z^-N = (1 - p z^-1 - g z^-(N+1)) / (1 - p z^-1)
    repetitive_num = np.zeros(N + 2)
    repetitive_num[N], repetitive_num[N + 1] = c2, g - c2 * p
    repetitive_den = np.zeros(N + 2)
    repetitive_den[0], repetitive_den[1], repetitive_den[N + 1] = 1.0, -p, -g
    expected = lfilter([b0, b1], [1.0], error) + lfilter(repetitive_num, repetitive_den, error)
    np.testing.assert_allclose(u, expected, atol=1e-12)


def test_repetitive_law_off_is_the_pd_alone():
    law = RepetitiveLaw(3.0, -2.0, 0.1, 0.9, 50.0, 4, repetitive=False)
    error = np.sin(np.arange(40.0))
    u = []
    for e in error:
        u.append(law.output(e))
        law.advance(e)
    np.testing.assert_allclose(u, lfilter([3.0, -2.0], [1.0], error), atol=1e-14)


def test_lq_law():
    assert lq_law(1.0, (0.5, 1.0, -1.0, 2.0), (2.0, 3.0, 4.0, 5.0), 10.0) == pytest.approx(
        10.0 - (1.0 + 3.0 - 4.0 + 10.0))


def test_periodic_reference_is_eq_27():
    t = np.linspace(0, 4, 17)
    w = 2 * np.pi / 2.0
    expected = np.sin(w * t) + 0.4 * (np.sin(2 * w * t) + np.cos(2 * w * t))
    np.testing.assert_allclose([periodic_reference(x, 2.0) for x in t], expected, atol=1e-15)


@pytest.mark.parametrize("name", FMUS)
def test_fmpy_validate_finds_no_problem(fmu_dir, name):
    assert validate_fmu(str(fmu_dir / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", FMUS)
def test_model_description_conforms_to_the_fmi2_schema(fmu_dir, name):
    from pathlib import Path

    import fmpy
    from lxml import etree

    schema_file = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(schema_file)))
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as archive:
        document = etree.fromstring(archive.read("modelDescription.xml"))
    assert schema.validate(document), schema.error_log


@pytest.mark.parametrize("name", FMUS)
def test_model_description_is_complete(fmu_dir, name):
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    assert root.find("DefaultExperiment").get("stepSize") == "0.001"
    declared_units = {u.get("name") for u in root.iter("Unit")}
    variables = root.find("ModelVariables")
    for variable in variables:
        assert variable.get("description"), variable.get("name")
        real = variable.find("Real")
        if real is not None:
            assert real.get("unit") in declared_units, variable.get("name")
    outputs = root.find("ModelStructure/Outputs")
    initial = root.find("ModelStructure/InitialUnknowns")
    assert outputs is not None and initial is not None
    for unknown in outputs:
        assert unknown.get("dependencies") is not None


def test_plant_outputs_do_not_depend_on_the_input_and_controllers_do(fmu_dir):
    def dependencies(name):
        with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as archive:
            root = ET.fromstring(archive.read("modelDescription.xml"))
        names = [v.get("name") for v in root.find("ModelVariables")]
        return {names[int(u.get("index")) - 1]: [names[int(i) - 1] for i in u.get("dependencies").split()]
                for u in root.find("ModelStructure/Outputs")}
    plant = dependencies("TwoMassPlant")
    assert plant["x1"] == plant["v1"] == plant["x2"] == plant["v2"] == []
    assert dependencies("RepetitiveController")["u"] == ["r", "y"]
    assert dependencies("LQController")["u"] == ["r", "x1", "v1", "x2", "v2"]


def test_reference_fmu_alone_shows_eq_27(fmu_dir):
    result = simulate_fmu(str(fmu_dir / "PeriodicReference.fmu"), output_interval=0.01)
    assert result["time"][-1] == pytest.approx(4.0)
    t = result["time"]
    w = 2 * np.pi / 2.0
    np.testing.assert_allclose(result["r"], np.sin(w * t) + 0.4 * (np.sin(2 * w * t) + np.cos(2 * w * t)),
                               atol=1e-12)


def test_plant_fmu_alone_follows_a_voltage_step(fmu_dir):
    from pathlib import Path
    steps = np.genfromtxt(Path(__file__).parents[1] / "examples" / "voltage_step.csv",
                          delimiter=",", names=True)
    result = simulate_fmu(str(fmu_dir / "TwoMassPlant.fmu"), input=steps, output_interval=0.001)
    # Static deflection under a constant force F = M u: K x = [F, 0] with the stiffness matrix K.
    K = np.array([[196.0 + 196.0, -196.0], [-196.0, 196.0 + 784.0]])
    static = np.linalg.solve(K, [5.59 * 0.5, 0.0])
    after = result["time"] > 0.1 + 1e-9
    # Undamped: x1 oscillates about its static deflection, between 0 and about twice it.
    assert np.mean(result["x1"][after]) == pytest.approx(static[0], rel=0.05)
    assert np.all(result["x1"][result["time"] <= 0.1] == 0.0)
