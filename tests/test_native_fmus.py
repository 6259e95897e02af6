"""The native FMUs (fmus/native/): each model's C twin on the package's FMI layer, no Python at run
time, sources inside, linux64 and win64.

- Each validates (fmpy, the FMI 2.0 schema) and declares exactly its Python twin's variables;
- twins agree: driven by the same inputs (those of the Python loop) over each paper's run, every
  native FMU equals its Python FMU to 1e-12 (relative to the signal's size); whole loops on native
  FMUs equal them on Python FMUs;
- a C host with no Python in the process runs them;
- slow group: fmpy compiles every FMU from its own sources/ and the result simulates as the
  shipped binary; every win64 binary runs under wine in a C host built with mingw-w64 and gives
  the linux64 outputs to 1e-12.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.cli import loop_stop_time, loop_systems
from cosim.loop_fmus import with_fmu_dir
from cosim.master import simulate

MODELS = ["TwoMassPlant", "RepetitiveController", "LQController", "PeriodicReference", "ServoAxis",
          "PIDController", "CrossCoupledController", "ContourReference", "ShapedReference"]
C_HOST_SOURCE = Path(__file__).parent / "c_host" / "fmi2_host.c"
HEADERS = Path(sys.modules["fmpy"].__file__).parent / "c-code"
#: the papers' main loops over their whole runs: paper 000's and 002's in the default group (a few
#: seconds), paper 001's 80 s move and every other loop in the slow one
MAIN_LOOPS = ["rc", "ccc-polygon"]


@pytest.fixture(scope="module")
def native_dir(fmu_dir):
    import build

    build.build_native()
    return build.NATIVE_FMUS


def _interface(description):
    return [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.start, v.min, v.max,
             v.unit, v.description) for v in description.modelVariables]


@pytest.mark.parametrize("name", MODELS)
def test_each_native_fmu_is_valid_and_declares_its_python_twins_variables(fmu_dir, native_dir, name):
    import fmpy
    from lxml import etree

    native = native_dir / f"{name}.fmu"
    assert validate_fmu(str(native)) == []
    schema = etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "schema" / "fmi2" /
                                             "fmi2ModelDescription.xsd")))
    with zipfile.ZipFile(native) as archive:
        assert schema.validate(etree.fromstring(archive.read("modelDescription.xml"))), schema.error_log
        names = archive.namelist()
    ours, twin = read_model_description(str(native)), read_model_description(str(fmu_dir / f"{name}.fmu"))
    assert _interface(ours) == _interface(twin)
    assert [(u.variable.name, [d.name for d in u.dependencies]) for u in ours.outputs] == \
        [(u.variable.name, [d.name for d in u.dependencies]) for u in twin.outputs]
    assert ours.coSimulation.needsExecutionTool is False and ours.guid != twin.guid
    # win64 and aarch64-linux wherever their cross compilers are installed (CI installs them; the
    # slow group runs every such binary under wine and qemu-aarch64)
    windows = {f"binaries/win64/{name}.dll"} if shutil.which("x86_64-w64-mingw32-gcc") else set()
    arm = {f"binaries/aarch64-linux/{name}.so"} if shutil.which("aarch64-linux-gnu-gcc") else set()
    assert {n for n in names if n.startswith("binaries/")} == {f"binaries/linux64/{name}.so", *windows, *arm}
    listed = ours.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert "fmi2_layer.c" in listed and all(f"sources/{f}" in names for f in listed)
    assert not any(n.startswith("resources/") for n in names)


def test_the_native_binaries_need_no_python(native_dir, tmp_path):
    for name in MODELS:
        binary = Path(extract(str(native_dir / f"{name}.fmu"), str(tmp_path / name))) / "binaries" / "linux64"
        needed = subprocess.run(["readelf", "-d", str(binary / f"{name}.so")], capture_output=True, text=True,
                                check=True).stdout
        libraries = sorted(line.split("[")[1].rstrip("]") for line in needed.splitlines() if "(NEEDED)" in line)
        assert libraries == ["libc.so.6", "libm.so.6"], (name, libraries)


def _compare(python_result, native_result, names, tolerance=1e-12, where=""):
    for column in names:
        ours, twin = native_result[column], python_result[column]
        scale = max(1.0, float(np.max(np.abs(twin))))
        difference = float(np.max(np.abs(ours - twin)))
        assert difference <= tolerance * scale, \
            f"{where} {column}: native - python = {difference:.3g} (scale {scale:.3g})"


def _component_twins(fmu_dir, native_dir, loop):
    """Each component of the loop, Python and native, driven by the same inputs: those the
    Python loop gave it over the paper's run."""
    system = loop_systems()[loop]()
    stop = loop_stop_time(loop)
    recorded = simulate(with_fmu_dir(system, fmu_dir), stop)  # every output
    for name, component in system.components.items():
        sources = {dst.split(".", 1)[1]: src for dst, src in
                   ((d, s) for s, d in system.connections) if dst.startswith(f"{name}.")}
        inputs = None
        if sources:
            inputs = np.zeros(len(recorded.time), dtype=[("time", float)] + [(v, float) for v in sources])
            inputs["time"] = recorded.time
            for variable, source in sources.items():
                inputs[variable] = recorded[source]
        runs = [simulate_fmu(str(folder / Path(component.fmu).name), stop_time=stop, output_interval=1e-3,
                             start_values=dict(component.parameters), input=inputs)
                for folder in (fmu_dir, native_dir)]
        outputs = [v.name for v in read_model_description(str(fmu_dir / Path(component.fmu).name)).modelVariables
                   if v.causality == "output" and v.type == "Real"]
        _compare(*runs, outputs, where=f"{loop}: {name}")


def _loop_twins(fmu_dir, native_dir, loop):
    """The whole loop on native FMUs against the loop on Python FMUs. In a closed loop the twins'
    last-bit differences circulate: the shaped input's move time is a root both find to brentq's
    tolerance (2e-12 s), which the PID's derivative amplifies in u (measured 1.6e-9 of 0.05 V,
    3e-8 relative) and the plant smooths again (1.6e-12 m/s in v1). The loops agree to 1e-11 in
    plant and references and 1e-8 in the control voltages; each FMU alone agrees to 1e-12."""
    system = loop_systems()[loop]()
    stop = loop_stop_time(loop)
    python_run = simulate(with_fmu_dir(system, fmu_dir), stop)
    native_run = simulate(with_fmu_dir(system, native_dir), stop)
    controls = [n for n in python_run.names if n.endswith((".u", ".ux", ".uy", ".u_applied"))]
    _compare(python_run, native_run, [n for n in python_run.names if n not in controls], tolerance=1e-11,
             where=loop)
    _compare(python_run, native_run, controls, tolerance=1e-8, where=loop)


@pytest.mark.parametrize("loop", MAIN_LOOPS)
def test_every_native_fmu_equals_its_python_twin_on_the_same_inputs_over_each_papers_run(fmu_dir, native_dir,
                                                                                         loop):
    _component_twins(fmu_dir, native_dir, loop)


@pytest.mark.parametrize("loop", MAIN_LOOPS)
def test_the_papers_loops_on_native_fmus_equal_them_on_python_fmus(fmu_dir, native_dir, loop):
    _loop_twins(fmu_dir, native_dir, loop)


@pytest.mark.slow
@pytest.mark.parametrize("loop", [name for name in loop_systems() if name not in MAIN_LOOPS])
def test_native_twins_equal_the_python_fmus_in_every_other_loop(fmu_dir, native_dir, loop):
    _component_twins(fmu_dir, native_dir, loop)
    _loop_twins(fmu_dir, native_dir, loop)


@pytest.fixture(scope="module")
def c_hosts(tmp_path_factory):
    """tests/c_host/fmi2_host.c for linux64, and for win64 where mingw-w64 is installed."""
    folder = tmp_path_factory.mktemp("hosts")
    hosts = {"linux64": folder / "fmi2_host"}
    subprocess.run([os.environ.get("CC", "gcc"), "-O1", "-Wall", "-Wextra", "-Werror", "-I", str(HEADERS),
                    str(C_HOST_SOURCE), "-o", str(hosts["linux64"]), "-ldl"], check=True)
    if shutil.which("x86_64-w64-mingw32-gcc"):
        hosts["win64"] = folder / "fmi2_host.exe"
        subprocess.run(["x86_64-w64-mingw32-gcc", "-O1", "-Wall", "-Wextra", "-Werror", "-I", str(HEADERS),
                        str(C_HOST_SOURCE), "-o", str(hosts["win64"])], check=True)
    return hosts


def _host_run(host, unpacked, name, platform, steps=300):
    description = read_model_description(str(unpacked))
    real = [v for v in description.modelVariables if v.type == "Real"]
    inputs = [v.valueReference for v in real if v.causality == "input" and v.min is None]
    outputs = [v.valueReference for v in real if v.causality == "output"]
    t = np.arange(steps) * 1e-3
    rows = np.column_stack([0.1 * np.sin(7.0 * (i + 1) * t) + 0.05 * (t > 0.1) for i in range(len(inputs))]) \
        if inputs else np.zeros((steps, 0))
    binary = unpacked / "binaries" / platform / f"{name}{'.dll' if platform == 'win64' else '.so'}"
    command = [str(host), str(binary), (unpacked / "resources").as_uri(), description.guid, "0.001",
               ",".join(map(str, inputs)) or "-", ",".join(map(str, outputs)) or "-"]
    if platform == "win64":
        command = ["wine", *command]
    done = subprocess.run(command, input="".join(" ".join(repr(float(u)) for u in row) + "\n" for row in rows),
                          capture_output=True, text=True, timeout=300, env=dict(os.environ, WINEDEBUG="-all"))
    assert done.returncode == 0, (name, platform, done.stderr[-2000:])
    return np.array([[float(x) for x in line.split()] for line in done.stdout.splitlines()])


def test_a_c_host_without_python_runs_a_native_fmu(native_dir, c_hosts, tmp_path):
    env = {key: value for key, value in os.environ.items() if key not in ("LD_PRELOAD", "VIRTUAL_ENV")}
    unpacked = Path(extract(str(native_dir / "TwoMassPlant.fmu"), str(tmp_path / "plant")))
    description = read_model_description(str(unpacked))
    done = subprocess.run([str(c_hosts["linux64"]), str(unpacked / "binaries" / "linux64" / "TwoMassPlant.so"),
                           (unpacked / "resources").as_uri(), description.guid, "0.001", "0", "1"],
                          input="1.0\n" * 100, capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    x1 = float(done.stdout.splitlines()[-1].split()[1])
    python = simulate_fmu(str(native_dir.parent / "TwoMassPlant.fmu"), stop_time=0.1, output_interval=1e-3,
                          input=np.array([(0.0, 1.0), (1.0, 1.0)], dtype=[("time", float), ("u", float)]))
    assert x1 == pytest.approx(float(python["x1"][-1]), rel=1e-12, abs=1e-15) and x1 > 0


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_every_win64_binary_runs_under_wine_and_gives_the_linux64_outputs(native_dir, c_hosts, tmp_path, name):
    if "win64" not in c_hosts or shutil.which("wine") is None:
        pytest.fail("the win64 test needs mingw-w64 and wine (apt-get install mingw-w64 wine): .ci/run installs them")
    unpacked = Path(extract(str(native_dir / f"{name}.fmu"), str(tmp_path / name)))
    linux = _host_run(c_hosts["linux64"], unpacked, name, "linux64")
    windows = _host_run(c_hosts["win64"], unpacked, name, "win64")
    assert linux.shape == windows.shape and linux.shape[0] == 301
    scale = np.maximum(1.0, np.max(np.abs(linux), axis=0))
    assert np.all(np.abs(windows - linux) <= 1e-12 * scale), float(np.max(np.abs(windows - linux) / scale))


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS + ["RepetitiveLoop", "ShapedPIDLoop", "ContourLoop"])
def test_every_native_fmu_compiles_from_its_sources_with_fmpy_and_simulates_as_shipped(native_dir, tmp_path, name):
    from fmpy.build import build_platform_binary

    unpacked = Path(extract(str(native_dir / f"{name}.fmu"), str(tmp_path / "unpacked")))
    shipped = simulate_fmu(str(unpacked), stop_time=0.3, output_interval=1e-3)
    (unpacked / "binaries" / "linux64" / f"{name}.so").unlink()
    build_dir = tmp_path / "build"
    build_dir.mkdir()
    build_platform_binary(unpacked, build_dir)
    assert (unpacked / "binaries" / "linux64" / f"{name}.so").is_file()
    compiled = simulate_fmu(str(unpacked), stop_time=0.3, output_interval=1e-3)
    for column in shipped.dtype.names:
        np.testing.assert_allclose(compiled[column], shipped[column], rtol=1e-12, atol=1e-15, err_msg=column)


@pytest.mark.slow
def test_cosim_run_all_on_native_fmus_reproduces_every_report_row(tmp_path):
    """`cosim --flavour native run all` against `cosim run all`: every number of every report row
    to 1e-9 (relative to its size)."""
    import json

    for flavour in ("python", "native"):
        done = subprocess.run([sys.executable, "-m", "cosim.cli", "--flavour", flavour, "run", "all", "--out",
                               str(tmp_path / flavour)], capture_output=True, text=True, timeout=1800)
        assert done.returncode == 0, done.stderr[-3000:]
    compared = 0
    for report in sorted((tmp_path / "python").glob("*/metrics.json")):
        rows = {r["metric"]: r for r in json.loads(report.read_text())["rows"]}
        native = {r["metric"]: r for r in json.loads((tmp_path / "native" / report.parent.name /
                                                      "metrics.json").read_text())["rows"]}
        assert native.keys() == rows.keys(), report.parent.name
        for metric, row in rows.items():
            ours, twin = native[metric]["ours"], row["ours"]
            if isinstance(twin, (int, float)) and not isinstance(twin, bool):
                assert abs(ours - twin) <= 1e-9 * max(1.0, abs(twin)), (metric, twin, ours)
                compared += 1
            else:
                assert ours == twin, metric
    assert compared > 100
