"""The statuses of every FMI call against the rules of FMI 2.0.x section 2.1.3, both builds.

A seeded random probe drives each build through call orders a co-simulation master produces (set
inputs, get outputs, doStep, a repeated step, a retry after a discard, tunable parameter changes,
fmi2Reset, FMU state save and restore) under each infeasible-pose policy, and checks every return:

* in Co-Simulation fmi2Discard may come only from the setters, fmi2DoStep and the status getters
  (modelica/fmi-standard#273, corrected in FMI 2.0.1): never from fmi2GetReal/Integer/Boolean;
* no fmi2Fatal, and never fmi2OK with a non-finite output;
* fmi2DoStep follows the policy, judged from what the probe itself set (not from the FMU's
  ``status``): a feasible pose is fmi2OK; an infeasible one is fmi2Discard (policy 0, unless the
  master repeats the discarded point and no set has changed a value since), fmi2Warning (1),
  fmi2OK (2).
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from test_fmu_support import INPUT_NAMES, KINDS, REAL_OUTPUT_NAMES, Slave

import stewart_core as sc

REF = sc.builtin_params("reference")
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
#: FMI 2.0.x section 2.1.3 in Co-Simulation: the statuses each kind of call may return here
#: (fmi2Pending needs asynchronous steps, which this FMU does not offer)
ALLOWED = {
    "get": {OK, WARNING, ERROR},
    "set": {OK, WARNING, DISCARD, ERROR},
    "doStep": {OK, WARNING, DISCARD, ERROR},
    "status getter": {OK, DISCARD, ERROR},
    "other": {OK, WARNING, ERROR},
}
H = 0.01
POSES = {
    "feasible": lambda rng: list(np.asarray(REF.home_pose) + rng.uniform(-0.02, 0.02, 6)),
    "out of stroke": lambda rng: [0.0, 0.0, 1.25 + rng.uniform(0.0, 0.1), 0.0, 0.0, 0.0],
    "nan": lambda rng: [0.0, 0.0, math.nan, 0.0, 0.0, 0.0],
}
TUNABLE_VALUES = {"platform.mass": (60.0, 80.0, 120.0), "friction.prismatic": (0.0, 100.0, 250.0)}


def _raw(call, *args) -> int:
    """The status of a raw fmpy fmi2* call (fmpy raises above fmi2Warning)."""
    try:
        result = call(*args)
    except FMICallException as exc:
        return exc.status
    return int(result)


class Probe:
    """One instance of a build and the probe's own account of what it set (the oracle)."""

    def __init__(self, kind: str, rng: np.random.Generator):
        self.s = Slave(kind=kind, logging_on=False)
        self.rng = rng
        self.fmu = self.s.fmu
        self.c = self.fmu.component
        self.out_vrs = (ctypes.c_uint * len(REAL_OUTPUT_NAMES))(*[self.s.vr[n] for n in REAL_OUTPUT_NAMES])
        self.in_vrs = (ctypes.c_uint * len(INPUT_NAMES))(*[self.s.vr[n] for n in INPUT_NAMES])
        self.saved: list[tuple[object, dict]] = []
        self.start()

    def start(self) -> None:
        self.policy = int(self.rng.integers(0, 3))
        self.s.init(infeasible_pose_policy=self.policy)
        self.o = {"t": 0.0, "last_start": None, "pose_kind": "feasible", "inputs": b"",
                  "params": {"platform.mass": REF.platform_mass_kg, "friction.prismatic": REF.friction_prismatic_N_s_m},
                  "discarded_at": None}
        self.set_pose("feasible")

    def check(self, kind: str, status: int, what: str) -> int:
        assert status in ALLOWED[kind], f"{what} returned {status} (policy {self.policy})"
        return status

    # ---- operations

    def set_pose(self, pose_kind: str | None = None) -> None:
        pose_kind = pose_kind or str(self.rng.choice(list(POSES)))
        values = POSES[pose_kind](self.rng) + [0.0] * 18
        status = self.check("set", _raw(self.fmu.fmi2SetReal, self.c, self.in_vrs, len(values),
                                         (ctypes.c_double * len(values))(*values)), "fmi2SetReal(inputs)")
        assert status == OK
        as_bytes = np.array(values).tobytes()
        if as_bytes != self.o["inputs"]:       # a changed value (bitwise): a repeat is evaluated anew
            self.o["discarded_at"] = None
        self.o["pose_kind"], self.o["inputs"] = pose_kind, as_bytes

    def tune(self) -> None:
        name = str(self.rng.choice(list(TUNABLE_VALUES)))
        value = float(self.rng.choice(TUNABLE_VALUES[name]))
        vr = (ctypes.c_uint * 1)(self.s.vr[name])
        status = self.check("set", _raw(self.fmu.fmi2SetReal, self.c, vr, 1, (ctypes.c_double * 1)(value)),
                            f"fmi2SetReal({name})")
        assert status == OK
        if value != self.o["params"][name]:
            self.o["discarded_at"] = None
        self.o["params"] = {**self.o["params"], name: value}

    def get(self) -> None:
        values = (ctypes.c_double * len(REAL_OUTPUT_NAMES))()
        status = self.check("get", _raw(self.fmu.fmi2GetReal, self.c, self.out_vrs, len(values), values),
                            "fmi2GetReal(outputs)")
        if status == OK:
            assert all(math.isfinite(x) for x in values), f"fmi2OK with a non-finite output (policy {self.policy})"
        value = (ctypes.c_int * 1)()
        self.check("get", _raw(self.fmu.fmi2GetInteger, self.c, (ctypes.c_uint * 1)(self.s.vr["status"]), 1, value),
                   "fmi2GetInteger(status)")
        assert (value[0] == 0) == (self.o["pose_kind"] == "feasible")

    def status_getters(self) -> None:
        real = ctypes.c_double()
        self.check("status getter", _raw(self.fmu.fmi2GetRealStatus, self.c, 2, ctypes.byref(real)),
                   "fmi2GetRealStatus(fmi2LastSuccessfulTime)")
        flag = ctypes.c_int()
        self.check("status getter", _raw(self.fmu.fmi2GetBooleanStatus, self.c, 3, ctypes.byref(flag)),
                   "fmi2GetBooleanStatus(fmi2Terminated)")
        assert flag.value == 0
        status = ctypes.c_int()
        self.check("status getter", _raw(self.fmu.fmi2GetStatus, self.c, 0, ctypes.byref(status)),
                   "fmi2GetStatus(fmi2DoStepStatus)")

    def do_step(self, repeat_last: bool = False) -> None:
        o = self.o
        t = o["last_start"] if repeat_last and o["last_start"] is not None else o["t"]
        status = self.check("doStep", _raw(self.fmu.fmi2DoStep, self.c, t, H, 1), f"fmi2DoStep({t})")
        feasible = o["pose_kind"] == "feasible"
        unchanged = o["discarded_at"] == t
        expected = OK if feasible else [DISCARD if not unchanged else OK, WARNING, OK][self.policy]
        assert status == expected, (f"doStep at {t} with a {o['pose_kind']} pose, policy {self.policy}, "
                                    f"repeat of a discard with nothing changed: {unchanged}")
        if status == DISCARD:
            o["discarded_at"] = t
        else:
            o["discarded_at"], o["last_start"], o["t"] = None, t, t + H

    def save(self) -> None:
        state = self.fmu.getFMUstate()
        self.saved.append((state, dict(self.o)))

    def restore(self) -> None:
        if not self.saved:
            return
        state, oracle = self.saved[int(self.rng.integers(0, len(self.saved)))]
        self.fmu.setFMUstate(state)
        self.o = dict(oracle)

    def reset(self) -> None:
        for state, _ in self.saved:
            self.fmu.freeFMUstate(state)
        self.saved.clear()
        self.check("other", _raw(self.fmu.fmi2Reset, self.c), "fmi2Reset")
        self.start()

    def free(self) -> None:
        for state, _ in self.saved:
            self.fmu.freeFMUstate(state)
        self.s.free()


OPERATIONS = ("set_pose", "tune", "get", "status_getters", "do_step", "repeat", "save", "restore", "reset")
WEIGHTS = np.array([6, 2, 5, 2, 8, 2, 1, 1, 0.3])


@pytest.mark.parametrize("kind", KINDS)
def test_every_call_order_returns_statuses_that_fmi_2_allows(kind):
    rng = np.random.default_rng(2026)
    probe = Probe(kind, rng)
    counts = dict.fromkeys(OPERATIONS, 0)
    policies_seen = {probe.policy}
    try:
        for _ in range(1500 if kind == "native" else 400):
            op = str(rng.choice(OPERATIONS, p=WEIGHTS / WEIGHTS.sum()))
            counts[op] += 1
            if op == "repeat":
                probe.do_step(repeat_last=True)
            else:
                getattr(probe, op)()
            policies_seen.add(probe.policy)
    finally:
        probe.free()
    assert min(counts.values()) > 0 and policies_seen == {0, 1, 2}, (counts, policies_seen)
