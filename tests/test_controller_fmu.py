"""The StewartController FMU: leg-space PD plus feedforward with direct feedthrough, held outputs on a
non-finite input, checked gains."""

from __future__ import annotations

import numpy as np
import pytest
from model_fmu_support import ModelSlave, built_model_fmu, run_compliance_checker

from fmu import controller_interface

LEGS = range(1, 7)
GROUPS = ("feedforward_force", "leg_length_ref", "leg_rate_ref", "leg_length", "leg_rate")


@pytest.fixture
def controller():
    slaves = []

    def make(**kw):
        s = ModelSlave("controller", **kw)
        slaves.append(s)
        return s

    yield make
    for s in slaves:
        s.free()


def set_inputs(s, values: dict[str, np.ndarray]) -> None:
    s.set(**{f"{g}[{i}]": float(values[g][i - 1]) for g in GROUPS for i in LEGS})


def outputs(s, group):
    return np.array(s.get(*(f"{group}[{i}]" for i in LEGS)))


def random_inputs(rng):
    return {"feedforward_force": rng.normal(200.0, 50.0, 6), "leg_length_ref": rng.uniform(0.8, 0.9, 6),
            "leg_rate_ref": rng.normal(0.0, 0.1, 6), "leg_length": rng.uniform(0.8, 0.9, 6),
            "leg_rate": rng.normal(0.0, 0.1, 6)}


def test_pd_plus_feedforward_with_direct_feedthrough(controller):
    s = controller()
    kp, kd, gain = 3.0e4, 700.0, 0.8
    assert s.init(kp=kp, kd=kd, feedforward_gain=gain) == 0
    rng = np.random.default_rng(3)
    for k in range(3):
        u = random_inputs(rng)
        set_inputs(s, u)                                # no doStep in between: direct feedthrough
        fb = kp * (u["leg_length_ref"] - u["leg_length"]) + kd * (u["leg_rate_ref"] - u["leg_rate"])
        assert np.allclose(outputs(s, "feedback_force"), fb, rtol=1e-14, atol=1e-9)
        assert np.allclose(outputs(s, "actuator_force"), gain * u["feedforward_force"] + fb, rtol=1e-14, atol=1e-9)
        assert s.get("status") == [0]
        assert s.step(k * 0.01, 0.01) == 0


def test_defaults_and_feedback_alone(controller):
    s = controller()
    assert s.init(feedforward_gain=0.0) == 0
    assert s.get("kp", "kd") == [controller_interface.DEFAULT_KP, controller_interface.DEFAULT_KD]
    u = random_inputs(np.random.default_rng(4))
    set_inputs(s, u)
    assert np.array_equal(outputs(s, "actuator_force"), outputs(s, "feedback_force"))


def test_gains_are_tunable_during_the_run(controller):
    s = controller()
    assert s.init() == 0
    u = random_inputs(np.random.default_rng(5))
    set_inputs(s, u)
    assert s.step(0.0, 0.01) == 0
    assert s.set(kp=0.0, kd=0.0) == 0
    assert np.array_equal(outputs(s, "feedback_force"), np.zeros(6))
    assert np.array_equal(outputs(s, "actuator_force"), u["feedforward_force"])


def test_a_non_finite_input_holds_the_outputs(controller):
    s = controller(logging_on=False)
    assert s.init() == 0
    u = random_inputs(np.random.default_rng(6))
    set_inputs(s, u)
    before = outputs(s, "actuator_force")
    for k, name in enumerate(("feedforward_force[1]", "leg_length_ref[3]", "leg_rate[6]")):   # first, any, last
        assert s.set(**{name: float("nan")}) == 0
        assert np.array_equal(outputs(s, "actuator_force"), before)   # fmi2OK, held, finite
        assert s.get("status") == [8]
        assert any(f"{name} = nan" in m for _, _, m in s.messages)
        assert s.step(0.01 * k, 0.01) == 0
        assert s.set(**{name: 0.0}) == 0 and s.get("status") == [0]
        before = outputs(s, "actuator_force")


@pytest.mark.parametrize(("name", "value", "text"), [
    ("kp", -1.0, "kp = -1.0: must be a finite number >= 0"),
    ("kd", float("inf"), "kd = inf: must be a finite number >= 0"),
    ("feedforward_gain", float("nan"), "feedforward_gain = nan: must be a finite number"),
])
def test_bad_gains_are_an_error_naming_the_value(controller, name, value, text):
    s = controller()
    assert s.init(**{name: value}) == 3
    assert any(text in m for m in s.errors()), s.errors()
    s2 = controller()
    assert s2.init() == 0
    assert s2.set(**{name: value}) == 3                          # and while stepping: rejected, old value kept
    assert any(text in m for m in s2.errors())
    assert s2.get(name) == [getattr(controller_interface, f"DEFAULT_{name.upper()}", 1.0)]


def test_fmpy_validation_passes():
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(built_model_fmu("controller"))) == []


def test_fmu_compliance_checker_passes(tmp_path):
    run_compliance_checker(built_model_fmu("controller"), tmp_path)


# ------------------------------------------------------------------------ the build of the closed loop's FMUs


def test_generated_headers_are_fresh():
    from fmu import c_header, models

    for spec in models.MODELS.values():
        text = c_header.model_header(spec.interface(), f"fmu/{spec.interface_module}.py")
        assert spec.header_path.read_text() == text, "run python -m fmu.c_header"


def test_build_model_fmu_reuses_an_up_to_date_fmu(tmp_path):
    from fmu import models

    path = models.build_model_fmu("controller", out_dir=tmp_path)
    assert path == tmp_path / "StewartController.fmu"
    assert not models.is_model_stale("controller", path)
    mtime = path.stat().st_mtime_ns
    assert models.build_model_fmu("controller", out_dir=tmp_path) == path
    assert path.stat().st_mtime_ns == mtime                 # reused, not rebuilt
    assert models.is_model_stale("controller", path, all_platforms=True)   # holds this machine's binary only
    path.write_bytes(b"not a zip")
    assert models.is_model_stale("controller", path)
    with pytest.raises(ValueError, match="unknown model 'plnat': use one of plant, controller, pose_source"):
        models.build_model_fmu("plnat", out_dir=tmp_path)


def test_cli_build_fmu_model_option(capsys):
    from pipelines.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["build-fmu", "--model", "plnat"])
    assert exc.value.code == 2
    assert "invalid choice: 'plnat'" in capsys.readouterr().err
