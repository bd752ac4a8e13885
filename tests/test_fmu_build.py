"""The built FMUs' archives and modelDescription.xml: validity, interface, reproducibility; the
native and pythonfmu builds declare identical variables (one interface table generates both)."""

from __future__ import annotations

import hashlib
import re
import zipfile

import pytest
from fmpy.validation import validate_fmu
from lxml import etree
from test_fmu_support import KINDS, built_fmu

import stewart_core as sc
from fmu import build, c_header, model_description
from fmu import stewart_platform_interface as spi


@pytest.fixture(scope="module", params=KINDS)
def kind(request):
    return request.param


@pytest.fixture(scope="module")
def fmu_file(kind):
    return built_fmu(kind)


@pytest.fixture(scope="module")
def xml(fmu_file):
    with zipfile.ZipFile(fmu_file) as zf:
        return zf.read("modelDescription.xml")


def test_fmpy_validate_reports_no_problems(fmu_file):
    assert validate_fmu(str(fmu_file)) == []


def test_model_description_validates_against_fmi2_xsd(xml):
    assert model_description.schema_problems(xml) == []


def test_archive_layout(fmu_file, kind, xml):
    with zipfile.ZipFile(fmu_file) as zf:
        names = set(zf.namelist())
        if kind == "pythonfmu":
            assert zf.read("resources/slavemodule.txt").decode().strip() == "stewart_platform_fmu"
    assert "documentation/index.html" in names
    if kind == "pythonfmu":
        required = ("binaries/linux64/StewartPlatform.so", "binaries/linux64/StewartPlatform_pythonfmu.so",
                    "resources/stewart_platform_fmu.py", "resources/stewart_platform_interface.py",
                    "resources/stewart_platform_derivatives.py", "resources/stewart_platform_framework.py",
                    "resources/stewart_core/__init__.py", "resources/stewart_core/vocabulary.py",
                    "resources/stewart_core/platforms/reference.toml")
        assert not any(n.startswith("binaries/win64/") for n in names)   # stock DLL without the shim: dropped
    else:
        required = ("binaries/linux64/StewartPlatform.so", "sources/fmu_framework.c", "sources/stewart_model.c",
                    "sources/stewart_kernel.c", "sources/sp_variables.h", "sources/fmi2Functions.h")
        assert not any(n.startswith("resources/") for n in names)        # no Python anywhere
        listed = {f.get("name") for f in etree.fromstring(xml).find("CoSimulation/SourceFiles")}
        assert listed == {n[len("sources/"):] for n in names if n.startswith("sources/") and n.endswith(".c")}
    for name in required:
        assert name in names
    assert not any("__pycache__" in n for n in names)


def test_header_and_capabilities(xml):
    root = etree.fromstring(xml)
    assert root.get("fmiVersion") == "2.0"
    kind = "native" if root.find("CoSimulation").get("needsExecutionTool") == "false" else "pythonfmu"
    assert root.get("guid") == build.expected_guid(kind, platforms="all")   # built_fmu: every platform
    assert root.find("DefaultExperiment").get("stepSize") == "0.001"
    categories = {c.get("name") for c in root.find("LogCategories")}
    assert {"logStatusError", "logStatusDiscard", "logStatusWarning"} <= categories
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
        # the geometry and the home pose are fixed (a platform does not move its joints mid-run);
        # payload, leg mass properties, friction, gravity and stroke may change during a run
        fixed = re.search(r"\.(base_joint|base_axis|platform_joint)\.|^home\.", spec.name) is not None
        assert sv.get("causality") == "parameter" and sv.get("variability") == ("fixed" if fixed else "tunable")
        real = sv.find("Real")
        assert real.get("unit") == spec.unit
        assert float(real.get("start")) == flat[spec.name]          # exact round trip
        assert sv.get("description") == spec.description
        if spec.name.endswith(".mass") or spec.name.startswith("stroke."):
            assert float(real.get("min")) == 5e-324       # exclusive > 0: the smallest positive double
        elif spec.min is not None:
            assert float(real.get("min")) == spec.min
    assert by_name["variant"].find("Integer").get("start") == "0"        # Integer: libcosim ignores Enumerations
    assert by_name["variant"].find("Integer").get("max") == "2"
    assert by_name["infeasible_pose_policy"].find("Integer").get("start") == "2"     # hold: every host reaches the end
    assert [by_name[n].get("variability") for n in ("variant", "infeasible_pose_policy", "estimate_derivatives")] == [
        "tunable", "tunable", "fixed"]
    assert by_name["estimate_derivatives"].find("Boolean").get("start") == "false"
    assert by_name["pose.yaw"].find("Real").get("displayUnit") == "deg"
    assert by_name["pose_dot.roll"].find("Real").get("displayUnit") == "deg/s"
    assert by_name["pose_ddot.pitch"].find("Real").get("displayUnit") == "deg/s2"


def test_model_structure_lists_exact_dependencies(xml):
    root = etree.fromstring(xml)
    variables = list(root.find("ModelVariables"))
    index = {sv.get("name"): str(i + 1) for i, sv in enumerate(variables)}
    group = {g: {index[f"{g}.{k}"] for k in (("x", "y", "z", "roll", "pitch", "yaw") if g.startswith("pose")
                                               else ("x", "y", "z"))}
             for g in ("pose", "pose_dot", "pose_ddot", "f_ext", "m_ext")}
    everything = set().union(*group.values())
    expected = {"leg_length[3]": group["pose"], "jacobian_cond": group["pose"],
                "leg_rate[2]": group["pose"] | group["pose_dot"],
                "leg_accel[6]": group["pose"] | group["pose_dot"] | group["pose_ddot"],
                "actuator_force[1]": everything, "joint_force[4].y": everything,
                "ujoint_moment[5].z": everything, "status": everything}
    structure = root.find("ModelStructure")
    outputs = {u.get("index"): set(u.get("dependencies").split()) for u in structure.find("Outputs")}
    assert set(outputs) == {str(i + 1) for i, sv in enumerate(variables) if sv.get("causality") == "output"}
    for name, deps in expected.items():
        assert outputs[index[name]] == deps, name
    params = {str(i + 1) for i, sv in enumerate(variables) if sv.get("causality") == "parameter"}
    initial = {u.get("index"): set(u.get("dependencies").split()) for u in structure.find("InitialUnknowns")}
    assert set(initial) == set(outputs)
    for idx, deps in initial.items():
        assert deps == outputs[idx] | params


def test_both_builds_declare_identical_variables_and_structure():
    def parts(kind):
        with zipfile.ZipFile(built_fmu(kind)) as zf:
            root = etree.fromstring(zf.read("modelDescription.xml"))
        return ([etree.tostring(sv) for sv in root.find("ModelVariables")],
                etree.tostring(root.find("ModelStructure")), etree.tostring(root.find("UnitDefinitions")))

    assert parts("native") == parts("pythonfmu")
    assert build.expected_guid("native") != build.expected_guid("pythonfmu")


def test_generated_c_header_is_fresh():
    assert c_header.HEADER.read_text() == c_header.c_header(), "run python -m fmu.c_header"


def test_build_is_reproducible_and_staleness_is_detected(tmp_path, fmu_file, kind):
    again = build.build_fmu(tmp_path / "again", kind=kind, platforms="all")

    def digests(fmu):
        with zipfile.ZipFile(fmu) as zf:
            return {n: hashlib.sha256(zf.read(n)).hexdigest() for n in zf.namelist()}

    # the entries that differ, by name (a byte-wise == of two FMUs makes pytest diff megabytes for
    # many minutes when it fails), then the whole archive, by digest
    first, second = digests(fmu_file), digests(again)
    assert [n for n in sorted(first.keys() | second.keys()) if first.get(n) != second.get(n)] == []
    assert hashlib.sha256(again.read_bytes()).digest() == hashlib.sha256(fmu_file.read_bytes()).digest()
    assert not build.is_stale(again, kind)
    assert build.is_stale(again, "pythonfmu" if kind == "native" else "native")
    assert build.is_stale(tmp_path / "missing.fmu")
    # an FMU built from other sources has another GUID
    with zipfile.ZipFile(again) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    entries["modelDescription.xml"] = entries["modelDescription.xml"].replace(
        build.built_guid(again).encode(), b"{00000000-0000-0000-0000-000000000000}")
    other = tmp_path / "other.fmu"
    with zipfile.ZipFile(other, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    assert build.is_stale(other, kind)


def test_interface_markdown_lists_every_variable():
    from fmu.interface import markdown_table

    text = markdown_table()
    for v in spi.variables():
        assert f"`{v.name}`" in text
