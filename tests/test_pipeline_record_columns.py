"""The runner's variable lists and columns come from the interface table (issue 11): the names, the
column slices and the MCAP field lists must be the ones the logs were written with before (literal
expectations below, written by hand from the interface documentation, not by the code under test)."""

from __future__ import annotations

from lxml import etree

from fmu import model_description
from fmu import stewart_platform_interface as interface
from pipelines import foxglove_layout, schemas
from pipelines import record as rec


def test_input_names_and_columns_are_the_interfaces_inputs_in_order():
    assert rec.INPUT_NAMES[:7] == ("pose.x", "pose.y", "pose.z", "pose.roll", "pose.pitch", "pose.yaw", "pose_dot.x")
    assert rec.INPUT_NAMES[-3:] == ("m_ext.x", "m_ext.y", "m_ext.z")
    assert len(rec.INPUT_NAMES) == interface.N_INPUTS == 24
    assert (rec.POSE, rec.POSE_DOT, rec.POSE_DDOT, rec.F_EXT, rec.M_EXT) == (
        slice(0, 6), slice(6, 12), slice(12, 18), slice(18, 21), slice(21, 24))


def test_output_names_and_columns_match_the_layout_of_the_logs():
    # as many as the modelDescription declares (the count is the table's; the columns below are the logs')
    xml = etree.fromstring(model_description.generate("{0}", "1980-01-01T00:00:00Z", model_description.BuildFacts(
        generation_tool="test", needs_execution_tool=False, log_categories=(), source_files=())))
    real_outputs = [v.get("name") for v in xml.iter("ScalarVariable")
                    if v.get("causality") == "output" and v.find("Real") is not None]
    assert rec.OUTPUT_NAMES == tuple(real_outputs) and len(rec.OUTPUT_NAMES) == interface.N_REAL_OUTPUTS
    assert rec.OUTPUT_NAMES[0] == "actuator_force[1]" and rec.OUTPUT_NAMES[23] == "leg_accel[6]"
    assert rec.OUTPUT_NAMES[24:27] == ("joint_force[1].x", "joint_force[1].y", "joint_force[1].z")
    assert rec.OUTPUT_NAMES[59:] == ("ujoint_moment[6].z", "jacobian_cond")
    assert (rec.FORCE, rec.LENGTH, rec.RATE, rec.ACCEL, rec.JOINT_FORCE, rec.UJOINT_MOMENT, rec.COND) == (
        slice(0, 6), slice(6, 12), slice(12, 18), slice(18, 24), slice(24, 42), slice(42, 60), 60)


def test_each_leg_field_takes_legs_1_to_6_of_its_own_variable():
    for field, cols in rec.LEG_COLUMNS:
        base, _, axis = field.rpartition("_") if field.endswith(("_x", "_y", "_z")) else (field, "", "")
        suffix = f".{axis}" if axis else ""
        assert rec.OUTPUT_NAMES[cols] == tuple(f"{base}[{i}]{suffix}" for i in range(1, 7)), field


def test_mcap_field_lists_and_plots_are_unchanged():
    assert schemas.LEG_STATES_FIELDS == ("actuator_force", "leg_length", "leg_rate", "leg_accel", "joint_force_x",
                                         "joint_force_y", "joint_force_z", "ujoint_moment_x", "ujoint_moment_y",
                                         "ujoint_moment_z")
    assert schemas.INPUT_FIELDS == ("pose", "pose_dot", "pose_ddot", "f_ext", "m_ext")
    assert rec.PLOTS == (("actuator_force", "Actuator force [N]"), ("leg_length", "Leg length [m]"),
                         ("leg_rate", "Leg rate [m/s]"))
    tree = foxglove_layout.layout()["layout"]["second"]
    assert tree == {"first": "Plot!actuator_force", "second": {"first": "Plot!leg_length", "second": "Plot!leg_rate",
                                                               "direction": "column"},
                    "direction": "column", "splitPercentage": 33.3}
