"""FmuSession.reset: one instance serves many simulations (the sweeps' workers reuse it case after case).
A simulation after a reset gives exactly the outputs of a fresh session with the same setup -- new
parameters, variant, step size and derivative estimation, nothing left from the simulation before --
and a setup the FMU rejects is an FmuError after which the next reset starts from a new instance."""

from __future__ import annotations

import numpy as np
import pytest

import stewart_core as sc
from pipelines import record as rec
from pipelines.errors import FmuError
from pipelines.fmu_session import FmuSession


@pytest.fixture(scope="module")
def fmu_file():
    from pipelines.runner import ensure_fmu

    return ensure_fmu(None, lambda _m: None)


def motion(params: sc.PlatformParams, n: int, h: float, amplitude_m: float) -> tuple[np.ndarray, np.ndarray]:
    """t_k = k h and the inputs (pose, pose_dot, pose_ddot, f_ext, m_ext) of a heave z = A sin(3 t)."""
    t = np.arange(n) * h
    inputs = np.zeros((n, len(rec.INPUT_NAMES)))
    inputs[:, :6] = params.home_pose
    inputs[:, 2] += amplitude_m * np.sin(3.0 * t)
    inputs[:, 8] = amplitude_m * 3.0 * np.cos(3.0 * t)
    inputs[:, 14] = -amplitude_m * 9.0 * np.sin(3.0 * t)
    inputs[:, 20] = 5.0                                    # f_ext.z [N]: the loads feed the outputs too
    return t, inputs


def simulate(session: FmuSession, t: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = len(t)
    out, status, fmi = np.zeros((n, len(rec.OUTPUT_NAMES))), np.zeros(n, np.int32), np.zeros(n, np.int8)
    assert session.step_batch(0, t, inputs, out, status, fmi) == n
    return out, status, fmi


SETUPS = [  # (platform, mass override, step [s], variant, estimate_derivatives, amplitude [m])
    ("reference", 30.0, 1e-3, "full", False, 0.02),
    ("reference", 80.0, 2e-3, "massless_legs", True, 0.03),
    ("irregular", None, 1e-3, "no_spin", False, 0.01),
]


def setup(i: int) -> tuple[dict, float, dict, np.ndarray, np.ndarray]:
    name, mass, h, variant, estimate, amplitude = SETUPS[i]
    params = sc.builtin_params(name)
    flat = sc.flatten_params(params)
    if mass is not None:
        flat["platform.mass"] = mass
    t, inputs = motion(params, 300, h, amplitude)
    kw = {"variant": variant, "estimate_derivatives": estimate, "stop_time": len(t) * h, "first_inputs": inputs[0]}
    return flat, h, kw, t, inputs


def test_a_reset_simulation_equals_a_fresh_one(fmu_file):
    fresh = []
    for i in range(len(SETUPS)):
        flat, h, kw, t, inputs = setup(i)
        with FmuSession(fmu_file, flat, h, **kw) as s:
            fresh.append(simulate(s, t, inputs))
    # the setups really differ (else equality below would prove nothing)
    assert not np.array_equal(fresh[0][0][:, rec.FORCE], fresh[1][0][:, rec.FORCE])

    session = FmuSession.instantiated(fmu_file)
    try:
        for rnd in range(2):                                 # each setup after each other one
            for i in range(len(SETUPS)):
                flat, h, kw, t, inputs = setup(i)
                session.reset(flat, h, **kw)
                out, status, fmi = simulate(session, t, inputs)
                np.testing.assert_array_equal(out, fresh[i][0], err_msg=f"setup {i}, round {rnd}")
                np.testing.assert_array_equal(status, fresh[i][1])
                np.testing.assert_array_equal(fmi, fresh[i][2])
        assert session.instances == 1 and session.resets == 2 * len(SETUPS) - 1
    finally:
        session.close()


def test_a_rejected_setup_then_a_good_one(fmu_file):
    flat, h, kw, t, inputs = setup(0)
    with FmuSession(fmu_file, flat, h, **kw) as s:
        expected = simulate(s, t, inputs)[0]
    with FmuSession(fmu_file, flat, h, **kw) as session:
        simulate(session, t, inputs)
        with pytest.raises(FmuError, match=r"platform\.mass = -5"):
            session.reset({**flat, "platform.mass": -5.0}, h, **kw)
        session.reset(flat, h, **kw)                         # a new instance from the same extraction
        np.testing.assert_array_equal(simulate(session, t, inputs)[0], expected)
        assert session.instances == 2
        with pytest.raises(FmuError, match="unknown variant 'fast'"):
            session.reset(flat, h, **{**kw, "variant": "fast"})
    with pytest.raises(FmuError, match="closed"):
        session.reset(flat, h, **kw)
