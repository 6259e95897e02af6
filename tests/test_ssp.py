"""Every experiment's system exports to SSP and loads back into the master with identical results."""
from __future__ import annotations

import io
import os
import re
import shutil
import zipfile
from dataclasses import asdict, replace

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd
from lxml import etree

from cosim.design import pid
from cosim.design.ccc import GAIN_SETS
from cosim.loops import fmu, two_mass_loop
from cosim.loops.contour import ccc_loop, uncoupled_loop
from cosim.loops.shaped_pid import pid_gains, shaped_pid_loop
from cosim.master import simulate
from cosim.ssp import NS, SSPError, export_ssp, load_ssp
from cosim.system import (ArchiveError, ArchiveLimits, Component, LinearTransformation, System,
                          WiringError, check_sizes)

RUN_S = 1.5

SYSTEMS = {
    "rc": lambda: two_mass_loop("rc"),
    "lq": lambda: two_mass_loop("lq", plant={"m1": 2.4}),
    "pd": lambda: two_mass_loop("pd"),
    "uncoupled": lambda: uncoupled_loop(asdict(GAIN_SETS["uncoupled"]), path="polygon"),
    "ccc": lambda: ccc_loop(asdict(GAIN_SETS["paper_optimal"]), path="corner"),
    "pid": lambda: shaped_pid_loop(pid_gains(pid.benchmark_design(), tau=1.0)),
}


def assert_same_run(system: System, loaded: System, stop_time: float = RUN_S) -> None:
    original, again = simulate(system, stop_time), simulate(loaded, stop_time)
    assert again.names == original.names
    assert np.array_equal(again.time, original.time)
    assert np.array_equal(again.values, original.values)  # bit for bit, not approximately


def assert_same_physics(system: System, loaded: System, scale: dict[str, float],
                        stop_time: float = RUN_S) -> None:
    """The loaded system computes the same physical run in the FMUs' declared units: every
    recorded value equals the original's times ``scale`` (1 where not listed), to rounding."""
    original, again = simulate(system, stop_time), simulate(loaded, stop_time)
    assert again.names == original.names
    for name in original.names:
        expected = original[name] * scale.get(name, 1.0)
        np.testing.assert_allclose(again[name], expected, rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(expected)), err_msg=name)


def ssd_root(path):
    with zipfile.ZipFile(path) as archive:
        return etree.fromstring(archive.read("SystemStructure.ssd"))


def rewritten(path, target, drop=(), ssd=lambda text: text):
    """A copy of the archive at ``path`` without the members ``drop`` and with the ssd edited."""
    with zipfile.ZipFile(path) as source, zipfile.ZipFile(target, "w") as copy:
        for member in source.namelist():
            if member == "SystemStructure.ssd":
                copy.writestr(member, ssd(source.read(member).decode()))
            elif member not in drop:
                copy.writestr(member, source.read(member))
    return target


@pytest.fixture(scope="module")
def rc_archive(fmu_dir, tmp_path_factory):
    return export_ssp(two_mass_loop("rc"), tmp_path_factory.mktemp("ssp") / "rc.ssp", stop_time=RUN_S)


@pytest.fixture(scope="module")
def pid_archive(fmu_dir, tmp_path_factory):
    return export_ssp(SYSTEMS["pid"](), tmp_path_factory.mktemp("ssp") / "pid.ssp", stop_time=RUN_S)


@pytest.mark.parametrize("name", SYSTEMS)
def test_every_experiment_system_round_trips_with_identical_results(name, fmu_dir, tmp_path):
    system = SYSTEMS[name]()
    path = export_ssp(system, tmp_path / f"{name}.ssp", stop_time=RUN_S)
    loaded = load_ssp(path, cache_dir=tmp_path / "cache")

    assert list(loaded.components) == list(system.components)
    for component, original in system.components.items():
        assert loaded.components[component].rate == original.rate
        assert loaded.components[component].fmu.read_bytes() == original.fmu.read_bytes()
        if name != "pid":  # its PID is rescaled into the units it declares (see the pid test)
            assert loaded.components[component].parameters == original.parameters
    assert list(loaded.connections) == list(system.connections)
    assert (loaded.step, loaded.start_time, loaded.stop_time) == (system.step, 0.0, RUN_S)
    # each FMU file once: the contour loops' two ServoAxis instances share one resource
    with zipfile.ZipFile(path) as archive:
        assert sorted(archive.namelist()) == sorted(
            {"SystemStructure.ssd", *(f"resources/{c.fmu.name}" for c in system.components.values())})
    if name == "pid":
        assert_same_physics(system, loaded, {"ctrl.e": 1000.0})  # e in the mm it declares
    else:
        assert_same_run(system, loaded)


def system_parameters(root) -> dict[str, tuple[str, str, str | None]]:
    """Hierarchical name -> (type, value, unit) of the one ParameterSet bound on the System."""
    (parameter_set,) = root.findall("ssd:System/ssd:ParameterBindings/ssd:ParameterBinding/"
                                    "ssd:ParameterValues/ssv:ParameterSet", NS)
    return {p.get("name"): (etree.QName(p[0]).localname, p[0].get("value"), p[0].get("unit"))
            for p in parameter_set.iterfind("ssv:Parameters/ssv:Parameter", NS)}


def test_the_ssd_is_valid_ssp_with_its_experiment_one_parameter_set_and_units(fmu_dir, tmp_path):
    path = export_ssp(two_mass_loop("pd"), tmp_path / "pd.ssp", name="paper000_pd", stop_time=20.0)
    again = export_ssp(two_mass_loop("pd"), tmp_path / "again.ssp", name="paper000_pd", stop_time=20.0)
    assert again.read_bytes() == path.read_bytes()  # reproducible: no time stamps
    ssd = read_ssd(str(path), validate=True)  # fmpy's reader against the SSP 1.0 schema
    assert ssd.name == "paper000_pd"
    assert [(c.name, c.source) for c in ssd.system.elements] == [
        ("ref", "resources/PeriodicReference.fmu"), ("ctrl", "resources/RepetitiveController.fmu"),
        ("plant", "resources/TwoMassPlant.fmu")]

    root = ssd_root(path)
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert (experiment.get("startTime"), experiment.get("stopTime")) == ("0.0", "20.0")
    step = experiment.find("ssd:Annotations/ssc:Annotation[@type='org.servo-fmu.cosim.master']/*", NS)
    assert step.get("stepSize") == "0.001"
    osp = experiment.find("ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']/"
                          "osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert osp.get("baseStepSize") == "0.001"  # libcosim's
    # one set for the archive, on the System, hierarchical names; the same set again on each
    # component it sets, with the FMU's names (what libcosim and Ecos apply)
    assert system_parameters(root) == {"ctrl.repetitive": ("Boolean", "false", None)}
    own = {c.get("name"): c.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet",
                                    NS) for c in root.iterfind(".//ssd:Component", NS)}
    assert [len(sets) for sets in own.values()] == [0, 1, 0]  # ref, ctrl, plant
    (ctrl_set,) = own["ctrl"]
    assert ctrl_set.get("name") == "paper000_pd"
    assert [(p.get("name"), p[0].get("value")) for p in ctrl_set.iterfind("ssv:Parameters/ssv:Parameter", NS)] == \
        [("repetitive", "false")]
    hints = {c.get("name"): c.find("ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']/"
                                   "osp:StepSizeHint", NS).get("value") for c in root.iterfind(".//ssd:Component", NS)}
    assert hints == {"ref": "0.001", "ctrl": "0.001", "plant": "0.001"}
    volt = root.find("ssd:Units/ssc:Unit[@name='V']/ssc:BaseUnit", NS)
    assert dict(volt.attrib) == {"kg": "1", "m": "2", "s": "-3", "A": "-1"}
    units = {c.get("name"): c.find("ssc:Real", NS).get("unit")
             for c in root.iterfind(".//ssd:Component[@name='plant']/ssd:Connectors/ssd:Connector", NS)}
    assert units == {"u": "V", "x1": "m", "v1": "m/s", "x2": "m", "v2": "m/s", "u_applied": "V"}


def test_the_experiment_of_the_archive_is_what_simulate_runs(rc_archive, tmp_path):
    loaded = load_ssp(rc_archive, cache_dir=tmp_path / "cache")
    result = simulate(loaded)
    assert result.time[0] == 0.0 and result.time[-1] == pytest.approx(RUN_S)
    with pytest.raises(WiringError, match="needs the experiment's stop time"):
        export_ssp(two_mass_loop("rc"), tmp_path / "no_stop.ssp")
    with pytest.raises(WiringError, match=r"stop_time = 0.0105 s is not a whole number of steps"):
        export_ssp(two_mass_loop("rc"), tmp_path / "bad_stop.ssp", stop_time=0.0105)


def test_integer_parameters_and_mm_units_are_written_as_such(fmu_dir, tmp_path):
    path = export_ssp(ccc_loop({}, path="polygon", reference={"sides": 512}), tmp_path / "ccc.ssp",
                      stop_time=1.0)
    root = ssd_root(path)
    parameters = system_parameters(root)
    assert {name: value for name, value in parameters.items() if name.startswith("ref.")} == {
        "ref.path": ("Integer", "1", None), "ref.sides": ("Integer", "512", None)}
    mm = root.find("ssd:Units/ssc:Unit[@name='mm']/ssc:BaseUnit", NS)
    assert (mm.get("m"), mm.get("factor")) == ("1", "0.001")
    # mm into mm, V into V: plain connections
    assert all(c.get("suppressUnitConversion") is None for c in root.iterfind(".//ssd:Connection", NS))


def test_paper_001s_pid_is_exported_in_the_units_it_declares(pid_archive, tmp_path):
    """The master feeds the PID metres where it declares mm (paper 001 works in m and N): the
    archive converts m -> mm explicitly (a LinearTransformation of factor 1000, as libcosim and
    Ecos convert no units) and rescales the gains into V/mm; the force F_ref [N] into uff [V]
    passes unchanged, and the file says so."""
    root = ssd_root(pid_archive)
    connections = {(c.get("startElement") + "." + c.get("startConnector"),
                    c.get("endElement") + "." + c.get("endConnector")): c
                   for c in root.iterfind(".//ssd:Connection", NS)}
    for converted, factor in ((("ref.r", "ctrl.r"), "1000.0"), (("plant.x1", "ctrl.y"), "1000.0"),
                              (("ref.F_ref", "ctrl.uff"), "1.0")):
        assert connections[converted].get("suppressUnitConversion") == "true"
        assert connections[converted].find("ssc:LinearTransformation", NS).attrib == {"factor": factor}
    assert connections[("ctrl.u", "plant.u")].get("suppressUnitConversion") is None  # V into V
    assert len(connections[("ctrl.u", "plant.u")]) == 0
    gains = SYSTEMS["pid"]().components["ctrl"].parameters
    parameters = system_parameters(root)
    for gain, unit in (("Kp", "V/mm"), ("Ki", "V/(mm.s)"), ("Kd", "V.s/mm")):
        kind, value, written_unit = parameters[f"ctrl.{gain}"]
        assert written_unit == unit and float(value) == pytest.approx(gains[gain] / 1000, rel=1e-15)
    assert parameters["ctrl.tau"] == ("Real", "1.0", "s")  # seconds stay seconds

    loaded = load_ssp(pid_archive, cache_dir=tmp_path / "cache")
    assert loaded.transformations == {"ctrl.r": LinearTransformation(1000.0),
                                      "ctrl.y": LinearTransformation(1000.0)}


def test_a_transformation_of_the_system_is_a_linear_transformation_in_the_archive(fmu_dir, tmp_path):
    system = reference_to_lq(offset=0.25)
    path = export_ssp(system, tmp_path / "shifted.ssp", stop_time=0.2)
    (linear,) = ssd_root(path).iterfind(".//ssd:Connection/ssc:LinearTransformation", NS)
    assert (linear.get("factor"), linear.get("offset")) == ("2.0", "0.25")
    loaded = load_ssp(path, cache_dir=tmp_path / "cache")
    assert loaded.transformations == system.transformations
    result = simulate(loaded)
    np.testing.assert_allclose(result["ctrl.u"], 3.0 * (2.0 * result["ref.r"] + 0.25), atol=1e-14)


def reference_to_lq(offset: float) -> System:
    return System({"ref": Component(fmu("PeriodicReference")),
                   "ctrl": Component(fmu("LQController"), {"Nbar": 3.0})},
                  [("ref.r", "ctrl.r")], transformations={"ctrl.r": LinearTransformation(2.0, offset)})


def test_a_step_and_a_component_rate_other_than_the_default_survive(fmu_dir, tmp_path):
    system = two_mass_loop("rc")
    system = replace(system.replace("ctrl", replace(system.components["ctrl"], rate=2)), step=5e-4)
    loaded = load_ssp(export_ssp(system, tmp_path / "multirate.ssp", stop_time=0.5),
                      cache_dir=tmp_path / "cache")
    assert loaded.step == 5e-4 and loaded.components["ctrl"].rate == 2
    assert loaded.components["plant"].rate == 1
    assert_same_run(system, loaded, stop_time=0.5)


def test_two_different_fmus_of_the_same_file_name_are_both_stored(fmu_dir, tmp_path):
    other = tmp_path / "other" / "ServoAxis.fmu"
    other.parent.mkdir()
    shutil.copy(fmu("PeriodicReference"), other)
    system = System({"axis": Component(fmu("ServoAxis")), "ref": Component(other, {"L": 0.5})}, [])
    path = export_ssp(system, tmp_path / "clash.ssp", stop_time=0.2)
    loaded = load_ssp(path, cache_dir=tmp_path / "cache")
    assert loaded.components["ref"].fmu.name == "ServoAxis_2.fmu"
    assert_same_run(system, loaded, stop_time=0.2)


def test_fmpys_own_ssp_simulator_runs_an_exported_archive(rc_archive):
    from fmpy.ssp.simulation import simulate_ssp

    result = simulate_ssp(str(rc_archive), stop_time=0.1, step_size=1e-3)
    assert np.all(np.isfinite(result["plant.x1"])) and np.any(result["ref.r"] != 0)


def test_a_missing_fmu_is_named(rc_archive, tmp_path):
    broken = rewritten(rc_archive, tmp_path / "broken.ssp", drop={"resources/TwoMassPlant.fmu"})
    with pytest.raises(SSPError, match=r"component 'plant' has source 'resources/TwoMassPlant.fmu', "
                                       r"which is not in the archive; its FMUs: .*RepetitiveController"):
        load_ssp(broken, cache_dir=tmp_path / "cache")


def test_a_connection_to_an_unknown_component_is_named(rc_archive, tmp_path):
    broken = rewritten(rc_archive, tmp_path / "broken.ssp",
                       ssd=lambda text: text.replace('endElement="plant"', 'endElement="motor"'))
    with pytest.raises(SSPError, match=r"broken.ssp: connection end 'motor.u': no component 'motor'"):
        load_ssp(broken, cache_dir=tmp_path / "cache")


def test_an_invalid_ssd_and_a_non_archive_are_refused(rc_archive, tmp_path):
    broken = rewritten(rc_archive, tmp_path / "broken.ssp",
                       ssd=lambda text: text.replace('kind="input"', 'kind="sideways"', 1))
    with pytest.raises(SSPError, match=r"(?s)Failed to validate SystemStructure.ssd.*sideways"):
        load_ssp(broken, cache_dir=tmp_path / "cache")
    not_zip = tmp_path / "plain.ssp"
    not_zip.write_text("<ssd/>")
    with pytest.raises(SSPError, match="plain.ssp is not a ZIP archive"):
        load_ssp(not_zip)
    empty = tmp_path / "empty.ssp"
    with zipfile.ZipFile(empty, "w") as archive:
        archive.writestr("resources/readme.txt", "")
    with pytest.raises(SSPError, match="empty.ssp is not an SSP archive: it has no SystemStructure.ssd"):
        load_ssp(empty)


def test_a_system_the_master_would_refuse_is_not_exported(fmu_dir, tmp_path):
    system = two_mass_loop("rc")
    with pytest.raises(WiringError, match="no component 'motor'"):
        export_ssp(replace(system, connections=[*system.connections, ("ctrl.u", "motor.u")]),
                   tmp_path / "bad.ssp", stop_time=1.0)
    with pytest.raises(WiringError, match="ctrl: no parameter 'gain'"):
        export_ssp(system.replace("ctrl", system.components["ctrl"].with_parameters(gain=2.0)),
                   tmp_path / "bad.ssp", stop_time=1.0)
    with pytest.raises(WiringError, match=r"ctrl.N = 2000.5: the FMU declares it Integer"):
        export_ssp(system.replace("ctrl", system.components["ctrl"].with_parameters(N=2000.5)),
                   tmp_path / "bad.ssp", stop_time=1.0)
    assert not (tmp_path / "bad.ssp").exists()


def test_an_archive_without_a_stated_step_needs_one(rc_archive, tmp_path):
    def without_step(text):
        start = text.index("<ssd:DefaultExperiment")
        end = text.index("</ssd:DefaultExperiment>") + len("</ssd:DefaultExperiment>")
        return text[:start] + text[end:]

    bare = rewritten(rc_archive, tmp_path / "bare.ssp", ssd=without_step)
    with pytest.raises(SSPError, match="states no communication step.*pass step="):
        load_ssp(bare, cache_dir=tmp_path / "cache")
    assert load_ssp(bare, step=2e-3, cache_dir=tmp_path / "cache").step == 2e-3


# A hostile archive: every bad input is one SSPError naming the archive and the member


def archive_with(path, members: dict[str, bytes], compress=zipfile.ZIP_DEFLATED):
    with zipfile.ZipFile(path, "w", compression=compress) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return path


def members_of(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def test_the_fmus_are_unpacked_into_a_new_private_folder_never_into_one_found(rc_archive, tmp_path):
    planted = tmp_path / "cache" / "cosim_ssp_planted"
    (planted / "archive" / "resources").mkdir(parents=True)
    (planted / "archive" / "resources" / "TwoMassPlant.fmu").write_bytes(b"planted by someone else")
    first = load_ssp(rc_archive, cache_dir=tmp_path / "cache")
    second = load_ssp(rc_archive, cache_dir=tmp_path / "cache")
    folders = {c.fmu.parents[2] for c in (*first.components.values(), *second.components.values())}
    assert len(folders) == 2 and planted not in folders
    for folder in folders:
        assert folder.stat().st_mode & 0o777 == 0o700
    assert first.components["plant"].fmu.read_bytes() == fmu("TwoMassPlant").read_bytes()


def test_only_the_fmus_the_ssd_references_are_unpacked(rc_archive, tmp_path):
    extra = {"resources/unused.bin": bytes(50 * 2**20), "docs/readme.txt": b"hello"}
    padded = archive_with(tmp_path / "padded.ssp", {**members_of(rc_archive), **extra})
    loaded = load_ssp(padded, cache_dir=tmp_path / "cache")
    unpacked = {p.relative_to(loaded.components["ref"].fmu.parents[1]).as_posix()
                for p in loaded.components["ref"].fmu.parents[1].rglob("*") if p.is_file()}
    assert unpacked == {"resources/PeriodicReference.fmu", "resources/RepetitiveController.fmu",
                        "resources/TwoMassPlant.fmu"}


@pytest.mark.parametrize("source, problem", [
    ("../../TwoMassPlant.fmu", "points outside the archive"),
    ("/etc/passwd", "points outside the archive"),
    ("resources/../../x.fmu", "points outside the archive"),
    ("file:///tmp/x.fmu", "points outside the archive"),
    ("resources/Missing.fmu", "is not in the archive"),
])
def test_a_source_outside_the_archive_is_refused(rc_archive, tmp_path, source, problem):
    broken = rewritten(rc_archive, tmp_path / "escape.ssp", ssd=lambda text: text.replace(
        'source="resources/TwoMassPlant.fmu"', f'source="{source}"'))
    with pytest.raises(SSPError, match=rf"escape.ssp: component 'plant' has source '{re.escape(source)}', "
                                       rf"which {problem}"):
        load_ssp(broken, cache_dir=tmp_path / "cache")


def test_a_zip_bomb_is_refused_before_it_inflates(rc_archive, tmp_path):
    members = members_of(rc_archive)
    members["resources/TwoMassPlant.fmu"] = bytes(40 * 2**20)  # 40 MiB of zeros, 40 kB packed
    bomb = archive_with(tmp_path / "bomb.ssp", members)
    assert bomb.stat().st_size < 2 * 2**20
    with pytest.raises(SSPError, match=r"bomb.ssp: member 'resources/TwoMassPlant.fmu' inflates "
                                       r"\d+:1 to 41943040 bytes; allowed: at most 100:1"):
        load_ssp(bomb, cache_dir=tmp_path / "cache")
    assert not list((tmp_path / "cache").rglob("TwoMassPlant.fmu"))


def test_a_member_fmu_that_is_no_zip_is_named(rc_archive, tmp_path):
    members = {**members_of(rc_archive), "resources/TwoMassPlant.fmu": b"not a zip at all"}
    broken = archive_with(tmp_path / "notzip.ssp", members)
    with pytest.raises(SSPError, match=r"notzip.ssp: component 'plant' \(member "
                                       r"'resources/TwoMassPlant.fmu'\): FMU file .* is not a ZIP archive"):
        load_ssp(broken, cache_dir=tmp_path / "cache")


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('stepSize="0.001"', 'stepSize="abc"'),
     r"stepSize = 'abc': allowed: a finite number of seconds > 0"),
    (lambda t: t.replace('stepSize="0.001"', 'stepSize="-1"'),
     r"stepSize = '-1': allowed: a finite number of seconds > 0"),
    (lambda t: t.replace('stopTime="1.5"', 'stopTime="INF"'),
     r"DefaultExperiment stopTime = 'INF': allowed: a finite number of seconds > startTime"),
    (lambda t: t.replace('stopTime="1.5"', 'stopTime="1.0005"'),
     r"stop_time = 1.0005 s is not a whole number of steps"),
    (lambda t: t.replace('name="ctrl"', 'name="plant"'), r"two elements are named 'plant'"),
    (lambda t: t.replace('name="ctrl.repetitive"', 'name="ctrl.gain"'), r"component 'ctrl'.*no parameter 'gain'"),
    (lambda t: t.replace('name="ctrl.repetitive"', 'name="motor.gain"'), r"parameters motor.gain name no component"),
    (lambda t: t.replace('<ssv:Boolean value="false"/>', '<ssv:Real value="NaN"/>'),
     r"parameter ctrl.repetitive = 'NaN': allowed: a number"),
    (lambda t: t.replace('unit="m"', 'unit="N"', 1), r"connector '.*' declares unit 'N' where its FMU declares 'm'"),
    (lambda t: t.replace("<?xml version='1.0' encoding='UTF-8'?>", "<?xml version='1.0'?>" + LAUGHS)
                .replace("<ssd:Elements>", "<ssd:Elements>&j;"), r"SystemStructure.ssd is not well-formed XML"),
    (lambda t: t.replace("<?xml version='1.0' encoding='UTF-8'?>",
                         "<?xml version='1.0'?><!DOCTYPE d [<!ENTITY e SYSTEM 'file:///etc/passwd'>]>")
                .replace("<ssd:Elements>", "<ssd:Elements>&e;"), r"SystemStructure.ssd has a DOCTYPE"),
])
def test_a_bad_ssd_value_is_named(pd_archive, tmp_path, edit, message):
    broken = rewritten(pd_archive, tmp_path / "bad.ssp", ssd=edit)
    with pytest.raises(SSPError, match=r"bad.ssp: .*" + message) as refused:
        load_ssp(broken, cache_dir=tmp_path / "cache")
    assert "root:" not in str(refused.value)  # no entity of the host's files was read


#: the "billion laughs": ten levels of entities, each ten of the one below
LAUGHS = ("<!DOCTYPE d [<!ENTITY a 'aaaaaaaaaa'>"
          + "".join(f"<!ENTITY {chr(98 + i)} '{('&' + chr(97 + i) + ';') * 10}'>" for i in range(9)) + "]>")


@pytest.fixture(scope="module")
def pd_archive(fmu_dir, tmp_path_factory):
    return export_ssp(two_mass_loop("pd"), tmp_path_factory.mktemp("ssp") / "pd.ssp", stop_time=1.5)


def test_connections_are_converted_by_the_archives_own_unit_definitions(rc_archive, tmp_path):
    """A tool's archive whose ssd declares plant.x1 in mm would be refused (the FMU says m);
    one that converts m into mm explicitly with a LinearTransformation is run as written."""
    def scaled(text):
        return text.replace('<ssd:Connection startElement="plant" startConnector="x1" endElement="ctrl" '
                            'endConnector="y"/>',
                            '<ssd:Connection startElement="plant" startConnector="x1" endElement="ctrl" '
                            'endConnector="y" suppressUnitConversion="true">'
                            '<ssc:LinearTransformation factor="2" offset="0.5"/></ssd:Connection>')
    loaded = load_ssp(rewritten(rc_archive, tmp_path / "scaled.ssp", ssd=scaled), cache_dir=tmp_path / "c")
    assert loaded.transformations == {"ctrl.y": LinearTransformation(2.0, 0.5)}
    result = simulate(loaded, 0.01)
    np.testing.assert_allclose(result["ctrl.e"], result["ref.r"] - (2.0 * result["plant.x1"] + 0.5),
                               atol=1e-12)


def test_parameter_sets_of_other_tools_are_applied_in_their_units(pd_archive, tmp_path):
    """A tool's archive: the system's set in a .ssv member, a component's own set with bare
    names, a value in another unit of the FMU's dimension (mm for a variable in m)."""
    def moved(text):
        start = text.index("<ssd:ParameterBindings>")
        end = text.index("</ssd:ParameterBindings>") + len("</ssd:ParameterBindings>")
        own = ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
               '<ssv:ParameterSet version="1.0" name="plant"><ssv:Parameters>'
               '<ssv:Parameter name="x1_start"><ssv:Real value="5" unit="mm"/></ssv:Parameter>'
               '</ssv:Parameters><ssv:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/>'
               '</ssc:Unit></ssv:Units></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>'
               '</ssd:ParameterBindings>')
        text = (text[:start] + '<ssd:ParameterBindings><ssd:ParameterBinding source="resources/pd.ssv"/>'
                '</ssd:ParameterBindings>' + text[end:])
        plant = text.index('source="resources/TwoMassPlant.fmu"')
        connectors_end = text.index("</ssd:Connectors>", plant) + len("</ssd:Connectors>")
        return text[:connectors_end] + own + text[connectors_end:]

    ssv = etree.tostring(ssd_root(pd_archive).find(".//ssv:ParameterSet", NS))
    members = {**members_of(rewritten(pd_archive, tmp_path / "moved.ssp", ssd=moved)), "resources/pd.ssv": ssv}
    loaded = load_ssp(archive_with(tmp_path / "tool.ssp", members), cache_dir=tmp_path / "cache")
    assert loaded.components["ctrl"].parameters == {"repetitive": False}
    assert loaded.components["plant"].parameters == {"x1_start": pytest.approx(0.005, rel=1e-15)}


def test_an_fmu_holding_a_zip_bomb_is_refused_at_load(rc_archive, tmp_path):
    members = members_of(rc_archive)
    with zipfile.ZipFile(io.BytesIO(members["resources/TwoMassPlant.fmu"])) as original:
        inner = {name: original.read(name) for name in original.namelist()}
    inner["binaries/linux64/TwoMassPlant.so"] = bytes(40 * 2**20)
    bombed = io.BytesIO()
    with zipfile.ZipFile(bombed, "w", zipfile.ZIP_DEFLATED) as fmu_file:
        for name, data in inner.items():
            fmu_file.writestr(name, data)
    members["resources/TwoMassPlant.fmu"] = bombed.getvalue()
    with pytest.raises(SSPError, match=r"inner.ssp: component 'plant' \(member 'resources/TwoMassPlant.fmu'\): "
                                       r"FMU 'resources/TwoMassPlant.fmu': member 'binaries/linux64/"
                                       r"TwoMassPlant.so' inflates \d+:1"):
        load_ssp(archive_with(tmp_path / "inner.ssp", members), cache_dir=tmp_path / "cache")


def test_members_that_unpack_to_more_than_the_limit_are_refused_unread(tmp_path):
    """The total limit, with a small one: members that do not compress well, together too big."""
    path = archive_with(tmp_path / "big.zip", {f"m{i}": os.urandom(600) for i in range(3)})
    with zipfile.ZipFile(path) as archive:
        check_sizes(archive, ["m0"], "big.zip", ArchiveLimits(total_bytes=1000))
        with pytest.raises(ArchiveError, match=r"big.zip: members unpack to more than 1000 bytes "
                                               r"\(at 'm1'\); allowed: at most 1000 bytes"):
            check_sizes(archive, ["m0", "m1", "m2"], "big.zip", ArchiveLimits(total_bytes=1000))
