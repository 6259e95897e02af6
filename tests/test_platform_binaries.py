"""Every binary the native FMUs carry for another platform, run there, gives the linux64 outputs.

Each native FMU (FMI 2.0 and 3.0, single and loop FMUs) carries binaries for linux64 (x86-64),
win64 (mingw-w64) and aarch64-linux (gcc-aarch64-linux-gnu), the cross-built ones where their
compilers are installed (.ci/run installs them). The FMI 2.0 archives name the aarch64 folder by
the FMI 3.0 platform tuple, ``aarch64-linux``, as FMI 2.0.4 (section 2.3) asks of every platform
other than 32- and 64-bit x86. A C host of tests/c_host/, built for the same platform the same way,
runs each binary: win64 under wine, aarch64-linux under qemu-aarch64 (user mode, with the cross
toolchain's glibc), linux64 natively. Every output at every step is compared with the linux64
binary's: the largest difference over the run, relative to the output's peak magnitude or, for an
output whose peak stays below 1 in its unit, absolute:

- single FMUs: 300 steps of 1 ms under an input sequence that moves every Real input (aarch64;
  win64 is tests/test_native_fmus.py's and tests/test_fmi3_fmus.py's);
- loop FMUs: their whole DefaultExperiment at its 1 ms step, the papers' figures (20 s, 80 s,
  6.4 s), on both platforms;
- what the README tells a tool on another platform: compiling the C files an archive lists
  (FMI 2.0: the modelDescription's SourceFiles, FMI 3.0: sources/buildDescription.xml) as C99
  with sources/ on the include path gives a binary that runs as the shipped one (aarch64 under
  qemu, 300 steps: equal to the last bit). In a GNU mode instead of -std=c99, gcc for aarch64
  fuses multiply-adds, which moved ShapedPIDLoop's u by 8.8e-10 V over its experiment.

Measured (Debian 12: gcc 12.2, mingw-w64 10, glibc 2.36, wine 8.0, qemu 7.2), identical for
the FMI 2.0 and FMI 3.0 archives. The single FMUs are equal on aarch64 but for ShapedReference
(2.2e-13: its design at initialisation calls libm). The loops:

    loop            aarch64-linux   win64
    RepetitiveLoop  0               5.6e-16 (u: 1.7e-11 V of 3.0e4 V)
    ShapedPIDLoop   6.3e-10         8.1e-11 (u, in V, its peak 0.052 V; x1, x2, r below 2e-14)
    ContourLoop     5.8e-15         5.8e-15 (eps, in mm)

Each platform's libm rounds some sines, cosines and exponentials otherwise in the last bit
(glibc's aarch64 code, mingw's; and x86-64 glibc picks its own variant by the CPU: these numbers
are from a CPU with FMA); the models compile with ``-std=c99``, so gcc fuses none of their own
operations. The PID's derivative in paper 001's loop amplifies those last bits of the shaped
reference's design. The bounds are the measured numbers with a margin of up to ten for other
CPUs and toolchain versions.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

HEADERS = Path(sys.modules["fmpy"].__file__).parent / "c-code"
HOSTS = Path(__file__).parent / "c_host"
SINGLES = ["TwoMassPlant", "RepetitiveController", "LQController", "PeriodicReference", "ServoAxis",
           "PIDController", "CrossCoupledController", "ContourReference", "ShapedReference"]
LOOPS = ["RepetitiveLoop", "ShapedPIDLoop", "ContourLoop"]
#: platform (its FMI 2.0 binaries/ folder) -> (its FMI 3.0 platform tuple, the cross compiler, the
#: command that runs one of its programs here, the library extension)
PLATFORMS = {"linux64": ("x86_64-linux", os.environ.get("CC", "gcc"), (), ".so"),
             "win64": ("x86_64-windows", "x86_64-w64-mingw32-gcc", ("wine",), ".dll"),
             "aarch64-linux": ("aarch64-linux", "aarch64-linux-gnu-gcc", ("qemu-aarch64",), ".so")}
#: the bound on relative_difference, on either platform (the measured numbers: see above)
SINGLE_BOUND = 1e-12
LOOP_BOUND = {"RepetitiveLoop": 1e-14, "ShapedPIDLoop": 1e-9, "ContourLoop": 1e-13}


@pytest.fixture(scope="module")
def archives(fmu_dir):
    """FMI version -> the folder of its native archives, every one built."""
    import build

    fmi2 = build.build_native() + build.build_native_loops()
    build.build_fmi3(fmi2)
    return {2: build.NATIVE_FMUS, 3: build.FMI3_FMUS}


def _sysroot(compiler: str) -> Path:
    """The cross toolchain's root (/usr/aarch64-linux-gnu on Debian): its dynamic loader and libc,
    which qemu-aarch64 loads in place of the machine's."""
    libc = subprocess.run([compiler, "-print-file-name=libc.so.6"], capture_output=True, text=True, check=True)
    return Path(libc.stdout.strip()).resolve().parent.parent


@pytest.fixture(scope="module")
def hosts(tmp_path_factory):
    """(FMI version, platform) -> the command that runs that version's C host built for that
    platform (its compiler and emulator must be installed: .ci/run installs them)."""
    folder = tmp_path_factory.mktemp("hosts")
    commands = {}
    for platform, (_, compiler, emulator, _) in PLATFORMS.items():
        missing = [tool for tool in (compiler, *emulator) if shutil.which(tool) is None]
        if missing:
            pytest.fail(f"the {platform} binaries need {', '.join(missing)}: .ci/run installs them")
        runner = [*emulator, "-L", str(_sysroot(compiler))] if emulator == ("qemu-aarch64",) else [*emulator]
        for version in (2, 3):
            host = folder / f"fmi{version}_host.{platform}"
            subprocess.run([compiler, "-O1", "-Wall", "-Wextra", "-Werror", "-I", str(HEADERS),
                            str(HOSTS / f"fmi{version}_host.c"), "-o", str(host),
                            *([] if platform == "win64" else ["-ldl"])], check=True)
            commands[version, platform] = [*runner, str(host)]
    return commands


def host_run(host: list[str], unpacked: Path, version: int, platform: str, steps: int, step: float,
             moved_inputs: bool) -> np.ndarray:
    """Rows "t y1 y2 ..." of every Real output of the FMU unpacked at ``unpacked``: after
    initialisation, then after each of ``steps`` steps of ``step`` s; every Real input without a
    range driven by a sine and a step (``moved_inputs``) or left at its start value."""
    description = read_model_description(str(unpacked))
    real = [v for v in description.modelVariables if v.type in ("Real", "Float64")]
    inputs = [v.valueReference for v in real if v.causality == "input" and v.min is None] if moved_inputs else []
    outputs = [v.valueReference for v in real if v.causality == "output"]
    t = np.arange(steps) * step
    rows = np.column_stack([0.1 * np.sin(7.0 * (i + 1) * t) + 0.05 * (t > 0.1) for i in range(len(inputs))]) \
        if inputs else np.zeros((steps, 0))
    identifier = description.coSimulation.modelIdentifier
    folder = platform if version == 2 else PLATFORMS[platform][0]
    binary = unpacked / "binaries" / folder / f"{identifier}{PLATFORMS[platform][3]}"
    if version == 2:
        resources, token = (unpacked / "resources").as_uri(), description.guid
    else:
        resources, token = str(unpacked / "resources") + os.sep, description.instantiationToken
    command = [*host, str(binary), resources, token, repr(step), ",".join(map(str, inputs)) or "-",
               ",".join(map(str, outputs)) or "-"]
    done = subprocess.run(command, input="".join(" ".join(repr(float(u)) for u in row) + "\n" for row in rows),
                          capture_output=True, text=True, timeout=1800, env=dict(os.environ, WINEDEBUG="-all"))
    assert done.returncode == 0, (identifier, platform, done.stderr[-2000:])
    result = np.array([[float(x) for x in line.split()] for line in done.stdout.splitlines()])
    assert result.shape == (steps + 1, 1 + len(outputs)), (identifier, platform, result.shape)
    return result


def relative_difference(result: np.ndarray, linux: np.ndarray) -> float:
    """max |result - linux| over the run, relative to each column's largest |linux|, or absolute
    where that is below 1."""
    scale = np.maximum(1.0, np.max(np.abs(linux), axis=0))
    return float(np.max(np.abs(result - linux) / scale))


def compare(archives, hosts, tmp_path, name: str, version: int, platform: str, loop: bool) -> float:
    unpacked = Path(extract(str(archives[version] / f"{name}.fmu"), str(tmp_path / name)))
    if loop:  # the whole DefaultExperiment, at its step
        experiment = read_model_description(str(unpacked)).defaultExperiment
        step = float(experiment.stepSize)
        steps = int(round(float(experiment.stopTime) / step))
    else:
        step, steps = 1e-3, 300
    linux = host_run(hosts[version, "linux64"], unpacked, version, "linux64", steps, step, not loop)
    other = host_run(hosts[version, platform], unpacked, version, platform, steps, step, not loop)
    assert np.max(np.abs(linux[-1, 1:] - linux[0, 1:])) > 0, "the outputs must move, or the test shows nothing"
    difference = relative_difference(other, linux)
    print(f"{name} FMI {version}.0 {platform}: largest relative difference from linux64 {difference:.3g}")
    return difference


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", SINGLES)
def test_every_single_fmus_aarch64_binary_under_qemu_gives_the_linux64_outputs(archives, hosts, tmp_path, name,
                                                                               version):
    assert compare(archives, hosts, tmp_path, name, version, "aarch64-linux", loop=False) <= SINGLE_BOUND


@pytest.mark.slow
@pytest.mark.parametrize("platform", ["aarch64-linux", "win64"])
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", LOOPS)
def test_every_loop_fmu_over_its_default_experiment_gives_the_linux64_outputs(archives, hosts, tmp_path, name,
                                                                              version, platform):
    assert compare(archives, hosts, tmp_path, name, version, platform, loop=True) <= LOOP_BOUND[name]


def listed_sources(unpacked: Path, version: int) -> list[str]:
    """The C files the archive tells a tool to compile, as paths under sources/."""
    if version == 2:
        root = ET.parse(unpacked / "modelDescription.xml").getroot()
        return [f.get("name") for f in root.find("CoSimulation/SourceFiles")]
    root = ET.parse(unpacked / "sources" / "buildDescription.xml").getroot()
    return [f.get("name") for f in root.iter("SourceFile")]


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", SINGLES + LOOPS)
def test_the_readmes_compile_of_the_listed_sources_runs_as_the_shipped_aarch64_binary(archives, hosts, tmp_path,
                                                                                    name, version):
    compiler = PLATFORMS["aarch64-linux"][1]
    unpacked = Path(extract(str(archives[version] / f"{name}.fmu"), str(tmp_path / "shipped")))
    shipped = host_run(hosts[version, "aarch64-linux"], unpacked, version, "aarch64-linux", 300, 1e-3, True)
    binary = unpacked / "binaries" / "aarch64-linux" / f"{name}.so"
    binary.unlink()
    sources = unpacked / "sources"
    subprocess.run([compiler, "-shared", "-fPIC", "-std=c99", "-O2", "-I", str(sources),
                    *(str(sources / f) for f in listed_sources(unpacked, version)), "-o", str(binary), "-lm"],
                   check=True)
    compiled = host_run(hosts[version, "aarch64-linux"], unpacked, version, "aarch64-linux", 300, 1e-3, True)
    assert np.max(np.abs(shipped[-1, 1:] - shipped[0, 1:])) > 0, "the outputs must move, or the test shows nothing"
    assert np.array_equal(compiled, shipped)
