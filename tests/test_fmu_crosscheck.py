"""``python -m fmu.crosscheck`` writes a folder that fmpy's cross-check validator accepts, and the FMU
reproduces its reference results."""

from __future__ import annotations

import numpy as np
from fmpy import simulate_fmu
from fmpy.cross_check import validate_result
from fmpy.cross_check.validate_vendor_repo import read_csv, validate_test_fmu
from test_fmu_support import Slave, built_fmu

from fmu.crosscheck import write_crosscheck


def test_crosscheck_folder_validates_and_fmu_reproduces_reference(tmp_path):
    model_dir = write_crosscheck(tmp_path, fmu=built_fmu())
    assert {p.name for p in model_dir.iterdir()} == {
        "StewartPlatform.fmu", "StewartPlatform_in.csv", "StewartPlatform_ref.csv", "StewartPlatform_ref.opt",
        "ReadMe.txt"}
    assert validate_test_fmu(str(model_dir)) == []

    inputs = read_csv(model_dir / "StewartPlatform_in.csv")
    ref = read_csv(model_dir / "StewartPlatform_ref.csv")
    in_names, out_names = inputs.dtype.names[1:], ref.dtype.names[1:]
    # step the FMU through the input table: outputs at t_k equal the reference at t_k
    slave = Slave()
    try:
        slave.init()
        times = inputs["time"]
        for k, t in enumerate(times):
            slave.set_named({n: inputs[n][k] for n in in_names})
            got = slave.fmu.getReal([slave.vr[n] for n in out_names])
            np.testing.assert_allclose(got, [ref[n][k] for n in out_names], rtol=1e-12, atol=1e-12)
            if k + 1 < len(times):
                slave.fmu.doStep(t, times[k + 1] - t)
    finally:
        slave.free()
    # and fmpy's own simulation passes fmpy's cross-check result validation
    result = simulate_fmu(str(model_dir / "StewartPlatform.fmu"), start_time=0.0, stop_time=2.0,
                          output_interval=0.01, input=inputs, output=list(out_names))
    assert not validate_result(result, ref, 0.0, 2.0)
