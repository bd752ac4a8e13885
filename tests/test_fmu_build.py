"""The built FMU's archive and modelDescription.xml: validity, interface, reproducibility."""

from __future__ import annotations

import zipfile

import pytest
from fmpy.validation import validate_fmu
from lxml import etree
from test_fmu_support import built_fmu

import stewart_core as sc
from fmu import build, model_description
from fmu import stewart_platform_interface as spi


@pytest.fixture(scope="module")
def fmu_file():
    return built_fmu()


@pytest.fixture(scope="module")
def xml(fmu_file):
    with zipfile.ZipFile(fmu_file) as zf:
        return zf.read("modelDescription.xml")


def test_fmpy_validate_reports_no_problems(fmu_file):
    assert validate_fmu(str(fmu_file)) == []


def test_model_description_validates_against_fmi2_xsd(xml):
    assert model_description.schema_problems(xml) == []


def test_archive_layout(fmu_file):
    with zipfile.ZipFile(fmu_file) as zf:
        names = set(zf.namelist())
        assert zf.read("resources/slavemodule.txt").decode().strip() == "stewart_platform_fmu"
    for required in ("binaries/linux64/StewartPlatform.so", "binaries/linux64/StewartPlatform_pythonfmu.so",
                     "resources/stewart_platform_fmu.py", "resources/stewart_platform_interface.py",
                     "resources/stewart_platform_derivatives.py", "resources/stewart_core/__init__.py",
                     "resources/stewart_core/platforms/reference.toml"):
        assert required in names
    assert not any("__pycache__" in n for n in names)


def test_header_and_capabilities(xml):
    root = etree.fromstring(xml)
    assert root.get("fmiVersion") == "2.0"
    assert root.get("guid") == build.expected_guid()
    assert root.get("generationDateAndTime").endswith("Z")
    cs = root.find("CoSimulation")
    assert cs.get("modelIdentifier") == "StewartPlatform"
    assert cs.get("canGetAndSetFMUstate") == "true"
    assert cs.get("canSerializeFMUstate") == "true"
    assert cs.get("canHandleVariableCommunicationStepSize") == "true"


def test_every_variable_has_description_and_every_real_a_declared_unit(xml):
    root = etree.fromstring(xml)
    declared = {u.get("name") for u in root.find("UnitDefinitions")}
    assert {"m", "rad", "s", "kg", "N", "N.m", "kg.m2", "m/s", "m/s2", "rad/s", "rad/s2", "N.s/m",
            "N.m.s/rad", "1"} <= declared
    for sv in root.find("ModelVariables"):
        assert sv.get("description"), sv.get("name")
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit") in declared, sv.get("name")


def test_interface_names_units_and_defaults(xml):
    root = etree.fromstring(xml)
    by_name = {sv.get("name"): sv for sv in root.find("ModelVariables")}
    ref = sc.builtin_params("reference")
    expected_inputs = ([f"pose.{k}" for k in ("x", "y", "z", "roll", "pitch", "yaw")]
                       + [f"pose_dot.{k}" for k in ("x", "y", "z", "roll", "pitch", "yaw")]
                       + [f"pose_ddot.{k}" for k in ("x", "y", "z", "roll", "pitch", "yaw")]
                       + [f"f_ext.{a}" for a in "xyz"] + [f"m_ext.{a}" for a in "xyz"])
    assert [n for n, sv in by_name.items() if sv.get("causality") == "input"] == expected_inputs
    assert by_name["pose.z"].find("Real").get("start") == repr(float(ref.home_pose[2]))
    assert by_name["pose.roll"].find("Real").get("unit") == "rad"
    assert by_name["pose_ddot.yaw"].find("Real").get("unit") == "rad/s2"
    assert by_name["m_ext.y"].find("Real").get("unit") == "N.m"
    outputs = ([f"actuator_force[{i}]" for i in range(1, 7)] + [f"leg_length[{i}]" for i in range(1, 7)]
               + [f"leg_rate[{i}]" for i in range(1, 7)] + [f"leg_accel[{i}]" for i in range(1, 7)]
               + [f"joint_force[{i}].{a}" for i in range(1, 7) for a in "xyz"]
               + [f"ujoint_moment[{i}].{a}" for i in range(1, 7) for a in "xyz"]
               + ["jacobian_cond", "status"])
    assert [n for n, sv in by_name.items() if sv.get("causality") == "output"] == outputs
    assert by_name["status"].find("Integer") is not None
    assert by_name["leg_accel[3]"].find("Real").get("unit") == "m/s2"
    flat = sc.flatten_params(ref)
    for spec in sc.PARAM_SPECS:
        sv = by_name[spec.name]
        assert sv.get("causality") == "parameter" and sv.get("variability") == "fixed"
        real = sv.find("Real")
        assert real.get("unit") == spec.unit
        assert float(real.get("start")) == flat[spec.name]          # exact round trip
        assert sv.get("description") == spec.description
        if spec.min is not None:
            assert float(real.get("min")) == spec.min
    assert by_name["variant"].find("Enumeration").get("start") == "0"
    assert by_name["estimate_derivatives"].find("Boolean").get("start") == "false"


def test_model_structure_lists_dependencies(xml):
    root = etree.fromstring(xml)
    variables = list(root.find("ModelVariables"))
    inputs = {str(i + 1) for i, sv in enumerate(variables) if sv.get("causality") == "input"}
    outputs = {str(i + 1) for i, sv in enumerate(variables) if sv.get("causality") == "output"}
    structure = root.find("ModelStructure")
    listed = structure.find("Outputs")
    assert {u.get("index") for u in listed} == outputs
    for unknown in listed:
        assert set(unknown.get("dependencies").split()) == inputs
    initial = structure.find("InitialUnknowns")
    assert {u.get("index") for u in initial} == outputs
    for unknown in initial:
        assert inputs <= set(unknown.get("dependencies").split())


def test_build_is_reproducible_and_staleness_is_detected(tmp_path, fmu_file):
    again = build.build_fmu(tmp_path / "again")
    assert again.read_bytes() == fmu_file.read_bytes()
    assert not build.is_stale(again)
    assert build.is_stale(tmp_path / "missing.fmu")
    # an FMU built from other sources has another GUID
    with zipfile.ZipFile(again) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    entries["modelDescription.xml"] = entries["modelDescription.xml"].replace(
        build.expected_guid().encode(), b"{00000000-0000-0000-0000-000000000000}")
    other = tmp_path / "other.fmu"
    with zipfile.ZipFile(other, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    assert build.is_stale(other)


def test_interface_markdown_lists_every_variable():
    from fmu.interface import markdown_table

    text = markdown_table()
    for v in spi.variables():
        assert f"`{v.name}`" in text
