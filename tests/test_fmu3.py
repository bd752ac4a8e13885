"""The FMI 3.0 FMU (fmu/build3.py): built from the same model and interface table as the FMI 2.0 FMU.

The FMI 2.0 build is the oracle: on the same inputs (set as arrays here, as scalars there) every
output, every status and every log message is the same, bit for bit; the kernel's exact Jacobian
answers both builds' derivative calls.  fmpy's FMU3Slave drives it (its raw, typed C functions where
a status is data), the C host tests/c_host/fmu3_host.c loads it with an empty environment from
awkward folders and under valgrind, and the binaries of the five platform tuples are read back.
"""

from __future__ import annotations

import ctypes
import re
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    defaultCallbacks,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave, fmi3Float64, fmi3Int32, fmi3ValueReference
from fmpy.validation import validate_fmu
from lxml import etree
from system_tools import require
from test_fmu_binaries import check_code_signature, check_macho_exports
from test_fmu_support import built_fmu, unzipped

from fmu import build, build3, freshness, native_build
from fmu import stewart_platform_interface as spi
from fmu.model_description3 import schema_problems3

FMI3_HEADERS = Path(__file__).resolve().parents[1] / "fmu" / "native" / "fmi3"
HOST_SOURCE = Path(__file__).parent / "c_host" / "fmu3_host.c"
SPEC = spi.variables()
VR2 = {v.name: vr for vr, v in enumerate(SPEC)}
N_OUT = spi.N_REAL_OUTPUTS
AWKWARD = ["with space", "copy (1)", "a+b", "50%", "Grüße", "x" * 120 + "_long"]
DISCARD, ERROR = 2, 3


def fmi3_functions() -> set[str]:
    """Every function the FMI 3.0 header declares (``FMI3_Export fmi3XTYPE fmi3X;``): fmpy loads
    them all, so the FMU exports them all (those it has no use for return fmi3Error)."""
    text = (FMI3_HEADERS / "fmi3Functions.h").read_text()
    return set(re.findall(r"FMI3_Export\s+\w+TYPE\s+(\w+)\s*;", text))


@pytest.fixture(scope="module")
def fmu3(tmp_path_factory) -> Path:
    if not native_build.zig_available():
        pytest.fail("ziglang is a dependency of the project: the FMU's binaries are built with it")
    return build3.build_fmu3(tmp_path_factory.mktemp("fmi3"), platforms="all")


@pytest.fixture(scope="module")
def md3(fmu3):
    return read_model_description(str(fmu3))


@pytest.fixture(scope="module")
def dir3(fmu3) -> str:
    return extract(str(fmu3))


class Pair:
    """The FMI 2.0 and the FMI 3.0 FMU, instantiated side by side, with their log messages."""

    def __init__(self, dir3: str, md3, **params):
        d2, md2 = unzipped("native")
        self.log2: list[tuple[int, str]] = []
        self.log3: list[tuple[int, str]] = []
        self.s2 = FMU2Slave(guid=md2.guid, unzipDirectory=d2, modelIdentifier="StewartPlatform", instanceName="a")
        self.s3 = FMU3Slave(guid=md3.guid, unzipDirectory=dir3, modelIdentifier="StewartPlatform", instanceName="b")
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._log2)
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        self._callbacks = callbacks
        self.s2.instantiate(callbacks=callbacks)
        self.s3.instantiate(logMessage=self._log3)
        for name, value in params.items():
            self.set_param(name, value)
        self.s2.setupExperiment(startTime=0.0)
        self.s2.enterInitializationMode()
        self.s2.exitInitializationMode()
        self.s3.enterInitializationMode(startTime=0.0)
        self.s3.exitInitializationMode()
        self.do2 = self.s2.dll.fmi2DoStep
        self.do3 = self.s3.dll.fmi3DoStep

    def _log2(self, env, name, status, category, message):
        self.log2.append((status, message.decode().replace("%%", "%")))

    def _log3(self, env, status, category, message):
        self.log3.append((status, message.decode()))

    def set_param(self, name: str, value) -> tuple[int, int]:
        vr = VR2[name]
        kind = SPEC[vr].type
        if kind == "Real":
            st2 = self.s2.dll.fmi2SetReal(self.s2.component, (ctypes.c_uint * 1)(vr), 1, (ctypes.c_double * 1)(value))
            st3 = self.s3.dll.fmi3SetFloat64(self.s3.component, (fmi3ValueReference * 1)(vr), 1,
                                             (fmi3Float64 * 1)(value), 1)
        else:
            st2 = self.s2.dll.fmi2SetInteger(self.s2.component, (ctypes.c_uint * 1)(vr), 1, (ctypes.c_int * 1)(value))
            st3 = self.s3.dll.fmi3SetInt32(self.s3.component, (fmi3ValueReference * 1)(vr), 1,
                                           (fmi3Int32 * 1)(value), 1)
        return st2, st3

    def set_inputs(self, x: np.ndarray) -> None:
        self.s2.setReal(list(range(24)), list(x))
        self.s3.setFloat64([0, 6, 12, 18, 21], list(x))

    def outputs(self) -> tuple[np.ndarray, np.ndarray]:
        a = np.array(self.s2.getReal(list(range(spi.N_INPUTS + 177, spi.N_INPUTS + 177 + N_OUT))))
        b = np.array(self.s3.getFloat64([201, 207, 213, 219, 225, 243, 261], nValues=N_OUT))
        return a, b

    def step(self, t: float, h: float) -> tuple[int, int]:
        e, term, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
        st2 = self.do2(self.s2.component, t, h, 1)
        st3 = self.do3(self.s3.component, t, h, True, ctypes.byref(e), ctypes.byref(term), ctypes.byref(early),
                       ctypes.byref(last))
        assert not (e.value or term.value or early.value)
        return st2, st3

    def free(self) -> None:
        self.s2.freeInstance()
        self.s3.freeInstance()


def test_output_vrs_are_the_fmi2_ones():
    # the arrays start where the FMI 2.0 scalars do (the value references Pair.outputs reads)
    assert [VR2[n] for n in ("actuator_force[1]", "leg_length[1]", "leg_rate[1]", "leg_accel[1]",
                             "joint_force[1].x", "ujoint_moment[1].x", "jacobian_cond")] == [201, 207, 213, 219, 225,
                                                                                          243, 261]
    assert VR2["status"] == 262 and VR2["infeasible_pose_policy"] == 200 and len(SPEC) == 263


def test_the_committed_array_table_is_generated_from_the_interface():
    from fmu import fmi3_interface

    assert fmi3_interface.HEADER.read_text() == fmi3_interface.c_header3(), "run python -m fmu.fmi3_interface"


def test_fmpy_validates_the_fmu_and_the_build_description(fmu3):
    assert validate_fmu(str(fmu3)) == []
    with zipfile.ZipFile(fmu3) as zf:
        names = set(zf.namelist())
        build_xml = zf.read("sources/buildDescription.xml")
        md = etree.fromstring(zf.read("modelDescription.xml"))
    assert schema_problems3(build_xml, "fmi3BuildDescription.xsd") == []
    listed = {f.get("name") for f in etree.fromstring(build_xml).iter("SourceFile")}
    assert listed == {n.removeprefix("sources/") for n in names if n.endswith(".c")}
    # the FMI 3.0 standard's platform tuples, one image each (no universal dylib)
    assert {"binaries/x86_64-linux/StewartPlatform.so", "binaries/aarch64-linux/StewartPlatform.so",
            "binaries/x86_64-windows/StewartPlatform.dll", "binaries/x86_64-darwin/StewartPlatform.dylib",
            "binaries/aarch64-darwin/StewartPlatform.dylib"} <= names
    cs = md.find("CoSimulation")
    assert md.get("fmiVersion") == "3.0" and md.get("instantiationToken") == build3.expected_token3(platforms="all")
    assert cs.get("hasEventMode") == "false" and cs.get("providesIntermediateUpdate") == "false"
    assert cs.get("providesDirectionalDerivatives") == cs.get("providesAdjointDerivatives") == "true"
    assert cs.get("canSerializeFMUState") == "true"


def test_staleness_is_the_fmi2_rule_with_the_fmi3_token(fmu3, tmp_path, monkeypatch):
    """One staleness check for both versions (fmu.build.is_stale with the version's row): fresh when the
    token is this build's; stale for other inputs, for an FMU that lost a platform, and across versions."""
    token = build3.built_token3(fmu3)
    assert token == build3.expected_token3(platforms="all") and not build3.is_stale3(fmu3)
    assert token != build.expected_guid("native", platforms="all") and build.is_stale(fmu3)   # not an FMI 2.0 FMU
    # five platform folders, one of them not the build's: neither the host nor the all build, whatever its token
    odd = tmp_path / "odd.fmu"
    with zipfile.ZipFile(fmu3) as src, zipfile.ZipFile(odd, "w") as dst:
        for name in src.namelist():
            dst.writestr(name.replace("binaries/aarch64-darwin/", "binaries/riscv64-linux/"), src.read(name))
    assert build3.built_token3(odd) == token and build3.is_stale3(odd)
    build.source_digest.cache_clear()                   # other compiler flags: other inputs, another token
    monkeypatch.setattr(native_build, "CFLAGS", (*native_build.CFLAGS, "-DOTHER"))
    # (a change of the flags edits fmu/native_build.py, which the FMU's freshness record would see;
    # patched in memory here, the record is dropped as that edit would void it)
    freshness.forget(fmu3)
    try:
        assert build3.is_stale3(fmu3)
    finally:
        build.source_digest.cache_clear()


def test_arrays_units_ranges_and_dependencies_are_the_interface_tables(fmu3):
    with zipfile.ZipFile(fmu3) as zf:
        md = etree.fromstring(zf.read("modelDescription.xml"))
    with zipfile.ZipFile(built_fmu("native")) as zf:
        md2 = etree.fromstring(zf.read("modelDescription.xml"))
    scalars2 = md2.find("ModelVariables").findall("ScalarVariable")
    arrays = {el.get("name"): el for el in md.find("ModelVariables")}
    dims = {name: tuple(int(d.get("start")) for d in el.findall("Dimension")) for name, el in arrays.items()}
    assert dims["pose"] == (6,) and dims["f_ext"] == (3,) and dims["m_ext"] == (3,)
    assert dims["actuator_force"] == dims["leg_accel"] == (6,)
    assert dims["joint_force"] == dims["ujoint_moment"] == (6, 3) and dims["jacobian_cond"] == ()
    for name, el in arrays.items():
        if name == "time":
            assert el.get("causality") == "independent"
            continue
        vr = int(el.get("valueReference"))
        n = int(np.prod(dims[name])) if dims[name] else 1
        elements = [sv.find("*") for sv in scalars2[vr:vr + n]]
        assert all(s.get("name").startswith(name) for s in scalars2[vr:vr + n]), name
        assert el.get("causality") == scalars2[vr].get("causality")
        assert el.get("variability") == scalars2[vr].get("variability")
        units = {e.get("unit") for e in elements}
        if len(units) == 1:
            assert el.get("unit") == units.pop() and el.get("displayUnit") == elements[0].get("displayUnit"), name
        else:      # pose: one array, two units; the description names each element's
            assert el.get("unit") is None and all(f"[{e.get('unit')}]" in el.get("description") for e in elements)
        for attr in ("min", "max"):
            assert el.get(attr) == elements[0].get(attr), (name, attr)
        if el.get("start") is not None:
            assert el.get("start").split() == [e.get("start") for e in elements], name
    # dependencies: the FMI 2.0 ModelStructure's (1-based indices of scalars) as whole arrays
    head = {}
    for name, el in arrays.items():
        vr = int(el.get("valueReference"))
        for k in range(int(np.prod(dims[name])) if dims[name] else 1):
            head[vr + k] = vr
    deps2: dict[int, set[int]] = {}
    for u in md2.find("ModelStructure").find("Outputs"):
        deps2.setdefault(head[int(u.get("index")) - 1], set()).update(
            head[int(i) - 1] for i in u.get("dependencies").split())
    deps3 = {int(o.get("valueReference")): {int(i) for i in o.get("dependencies").split()}
             for o in md.find("ModelStructure").findall("Output")}
    assert deps3 == deps2 and deps3[207] == {0}


def _inputs(rng, k: int) -> np.ndarray:
    x = np.zeros(24)
    x[2] = 0.75
    x[:6] += rng.normal(0, 0.05, 6)
    x[6:18] = rng.normal(0, 0.5, 12)
    x[18:] = rng.normal(0, 50, 6)
    if k % 37 == 20:
        x[2] = 2.0                    # out of the stroke
    if k == 55:
        x[4] = np.nan                 # an invalid input
    return x


@pytest.mark.parametrize("policy", [0, 1, 2])
def test_every_output_status_and_message_equals_the_fmi2_builds(dir3, md3, policy):
    pair = Pair(dir3, md3, infeasible_pose_policy=policy)
    rng = np.random.default_rng(policy)
    t, statuses = 0.0, set()
    try:
        for k in range(120):
            pair.set_inputs(_inputs(rng, k))
            if k == 60:   # tunable parameters in step mode: a valid and a rejected change
                assert pair.set_param("platform.mass", 95.0) == (0, 0)
                assert pair.set_param("platform.mass", -1.0) == (ERROR, ERROR)
            a, b = pair.outputs()
            assert a.tobytes() == b.tobytes(), k
            assert pair.s2.getInteger([262]) == pair.s3.getInt32([262]), k
            st = pair.step(t, 1e-3 * (1 + k % 3))
            assert st[0] == st[1], k
            statuses.add(st[0])
            if st[0] != DISCARD:
                t += 1e-3 * (1 + k % 3)
        assert pair.log3 and [(s, m.replace("fmi3", "fmi2")) for s, m in pair.log3] == pair.log2
    finally:
        pair.free()
    assert statuses == {0, {0: DISCARD, 1: 1, 2: 0}[policy]}


def test_a_discarded_step_leaves_the_fmu_as_before_the_call(dir3, md3):
    pair = Pair(dir3, md3, infeasible_pose_policy=0)
    s3 = pair.s3
    try:
        pair.step(0.0, 1e-3)
        x = np.zeros(24)
        x[2] = 2.0
        pair.set_inputs(x)
        before = s3.getFloat64([201, 207, 213, 219, 225, 243, 261, 263], nValues=N_OUT + 1)
        state = s3.getFMUState()
        e, term, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double(-1.0)
        st = pair.do3(s3.component, 1e-3, 1e-3, True, ctypes.byref(e), ctypes.byref(term), ctypes.byref(early),
                      ctypes.byref(last))
        assert st == DISCARD and last.value == 1e-3 and not term.value
        assert s3.getFloat64([201, 207, 213, 219, 225, 243, 261, 263], nValues=N_OUT + 1) == before
        # the state taken before the call is that state: restored, the same call is discarded again
        s3.setFMUState(state)
        st = pair.do3(s3.component, 1e-3, 1e-3, True, ctypes.byref(e), ctypes.byref(term), ctypes.byref(early),
                      ctypes.byref(last))
        assert st == DISCARD
        s3.freeFMUState(state)
    finally:
        pair.free()


def test_directional_and_adjoint_derivatives_are_the_kernels_jacobian(dir3, md3):
    pair = Pair(dir3, md3)
    try:
        rng = np.random.default_rng(7)
        x = _inputs(rng, 0)
        pair.set_inputs(x)
        known3, out3 = [0, 6, 12, 18, 21], [201, 207, 213, 219, 225, 243, 261]
        seed = rng.normal(size=24)
        d3 = pair.s3.getDirectionalDerivative(out3, known3, list(seed), nSensitivity=N_OUT)
        d2 = pair.s2.getDirectionalDerivative(list(range(201, 262)), list(range(24)), list(seed))
        assert np.array(d3).tobytes() == np.array(d2).tobytes()
        # adjoint: seed^T J, J's columns from the FMI 2.0 build's directional derivatives
        w = rng.normal(size=N_OUT)
        adj = pair.s3.getAdjointDerivative(out3, known3, list(w), nSensitivity=24)
        columns = [pair.s2.getDirectionalDerivative(list(range(201, 262)), [j], [1.0]) for j in range(24)]
        expected = [sum(wi * ci for wi, ci in zip(w, col, strict=True) if wi != 0.0) for col in columns]
        assert adj == expected
        assert any(adj)
        # a seed that does not fit the knowns' 24 elements is refused
        with pytest.raises(FMICallException, match="fmi3GetDirectionalDerivative"):
            pair.s3.getDirectionalDerivative(out3, known3, [1.0] * 23, nSensitivity=N_OUT)
        assert any("nSeed = 23" in m for _, m in pair.log3)
    finally:
        pair.free()


def test_fmu_states_serialise_and_foreign_or_corrupt_states_are_refused(dir3, md3):
    pair = Pair(dir3, md3, estimate_derivatives=0)
    s3 = pair.s3
    rng = np.random.default_rng(3)
    try:
        for k in range(5):
            pair.set_inputs(_inputs(rng, k))
            pair.step(k * 1e-3, 1e-3)
        blob = s3.serializeFMUState(s3.getFMUState())
        x = _inputs(rng, 9)
        trace = []
        for k in range(5, 8):
            pair.set_inputs(x)
            trace.append(s3.getFloat64([201, 261, 263], nValues=8))
            pair.step(k * 1e-3, 1e-3)
        s3.setFMUState(s3.deserializeFMUState(blob))
        again = []
        for k in range(5, 8):
            pair.set_inputs(x)
            again.append(s3.getFloat64([201, 261, 263], nValues=8))
            pair.step(k * 1e-3, 1e-3)
        assert again == trace
        bad = bytearray(blob)
        bad[len(bad) // 2] ^= 1
        fmi2_state = pair.s2.serializeFMUState(pair.s2.getFMUState())
        for wrong, why in ((bytes(bad), "checksum mismatch"), (blob[:-1], "size"), (bytes(fmi2_state), "bad magic")):
            with pytest.raises(FMICallException):
                s3.deserializeFMUState(wrong)
            assert why in pair.log3[-1][1], pair.log3[-1]
        assert s3.getFloat64([263], nValues=1) == [8e-3]      # unchanged by the refusals
    finally:
        pair.free()


def test_array_calls_are_checked_and_name_the_variable(dir3, md3):
    pair = Pair(dir3, md3)
    s3, c = pair.s3, pair.s3.component
    f = s3.dll

    def vrs(*v):
        return (fmi3ValueReference * len(v))(*v)

    values = (fmi3Float64 * 64)()
    try:
        assert f.fmi3GetFloat64(c, vrs(0), 1, values, 5) == ERROR                 # pose has 6 elements
        assert "nValues = 5, but the 1 value references have 6 elements" in pair.log3[-1][1]
        assert f.fmi3GetFloat64(c, vrs(3), 1, values, 1) == ERROR                 # inside pose
        assert "inside an array" in pair.log3[-1][1]
        assert f.fmi3SetFloat64(c, vrs(201), 1, values, 6) == ERROR               # an output
        assert "cannot set output actuator_force" in pair.log3[-1][1]
        assert f.fmi3SetFloat64(c, vrs(263), 1, values, 1) == ERROR               # time
        assert f.fmi3GetInt32(c, vrs(201), 1, (fmi3Int32 * 6)(), 6) == ERROR      # not an Int32
        assert "(actuator_force) is not a Int32 variable" in pair.log3[-1][1]
        assert f.fmi3GetFloat32(c, vrs(0), 1, (ctypes.c_float * 6)(), 6) == ERROR
        assert f.fmi3SetFloat64(c, vrs(24), 1, values, 1) == ERROR                # fixed parameter in step mode
        assert "leg[1].base_joint.x" in pair.log3[-1][1]
        assert f.fmi3EnterEventMode(c) == ERROR and "no event mode" in pair.log3[-1][1]
        x = np.zeros(24)
        x[2], x[10] = 0.75, np.nan
        pair.set_inputs(x)                                                        # held outputs, status 8
        assert f.fmi3GetFloat64(c, vrs(201), 1, values, 6) == 0 and all(np.isfinite(values[:6]))
        assert s3.getInt32([262]) == [8]
    finally:
        pair.free()


def test_instantiation_is_checked(dir3, md3):
    s3 = FMU3Slave(guid="{not-this-fmu}", unzipDirectory=dir3, modelIdentifier="StewartPlatform")
    with pytest.raises(Exception, match="instantiate"):
        s3.instantiate()
    s3 = FMU3Slave(guid=md3.guid, unzipDirectory=dir3, modelIdentifier="StewartPlatform")
    with pytest.raises(Exception, match="instantiate"):
        s3.instantiate(eventModeUsed=True)      # hasEventMode = false


# ------------------------------------------------------------------ the binaries

FMI3 = fmi3_functions()


def test_every_platform_tuple_exports_exactly_the_fmi3_functions(dir3):
    import lief

    assert len(FMI3) == 75 and "fmi3GetAdjointDerivative" in FMI3
    root = Path(dir3) / "binaries"
    for plat in ("x86_64-linux", "aarch64-linux"):
        elf = lief.ELF.parse(str(root / plat / "StewartPlatform.so"))
        arch = lief.ELF.ARCH.X86_64 if plat.startswith("x86_64") else lief.ELF.ARCH.AARCH64
        assert elf.header.machine_type == arch
        exported = {s.name for s in elf.dynamic_symbols if s.shndx != 0 and s.visibility ==
                    lief.ELF.Symbol.VISIBILITY.DEFAULT and s.binding == lief.ELF.Symbol.BINDING.GLOBAL}
        assert exported == FMI3, plat
        assert set(elf.libraries) <= {"libc.so.6", "libm.so.6"}
        versions = {a.name for r in elf.symbols_version_requirement for a in r.get_auxiliary_symbols()}
        assert max(tuple(int(x) for x in v.removeprefix("GLIBC_").split(".")) for v in versions) <= (2, 17)
    pe = lief.PE.parse(str(root / "x86_64-windows" / "StewartPlatform.dll"))
    assert {e.name for e in pe.get_export().entries} == FMI3
    for plat, cpu in (("x86_64-darwin", lief.MachO.Header.CPU_TYPE.X86_64),
                      ("aarch64-darwin", lief.MachO.Header.CPU_TYPE.ARM64)):
        data = (root / plat / "StewartPlatform.dylib").read_bytes()
        image = lief.MachO.parse(str(root / plat / "StewartPlatform.dylib")).at(0)
        assert image.header.cpu_type == cpu
        check_macho_exports(image, {"_" + n for n in FMI3})
        assert list(image.build_version.minos) == [11, 0, 0]
        if cpu == lief.MachO.Header.CPU_TYPE.ARM64:
            check_code_signature(data, bytes(image.code_signature.content), image.code_signature.data_offset)


# ------------------------------------------------------------------ a C host

@pytest.fixture(scope="module")
def host3(tmp_path_factory) -> Path:
    cc = require("cc")
    exe = tmp_path_factory.mktemp("c_host3") / "fmu3_host"
    subprocess.run([*cc, "-std=c99", "-g", "-Wall", "-Werror", f"-I{FMI3_HEADERS}", "-o", str(exe), str(HOST_SOURCE),
                    "-ldl", "-lm"], check=True, timeout=120)
    return exe


def _run_host3(host3, fmu3, md3, root: Path, name: str, prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    target = root / name / "StewartPlatform"
    with zipfile.ZipFile(fmu3) as zf:
        zf.extractall(target)
    (target / "binaries" / "x86_64-linux" / "StewartPlatform.so").chmod(0o755)
    return subprocess.run([*prefix, str(host3), str(target), "StewartPlatform", md3.guid, "30"], capture_output=True,
                          text=True, timeout=300, env={"PATH": "/usr/bin:/bin"}, cwd=root)


def _check_host3(proc, dir3, md3) -> None:
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 32 and lines[-1] == "discard,2,1,1,1", lines[-1]
    pair = Pair(dir3, md3)    # the FMI 2.0 build on the host's inputs and steps
    try:
        for k, line in enumerate(lines[:-1]):
            values = [float(v) for v in line.split(",")]
            t, x, y = values[0], np.array(values[1:25]), np.array(values[25:25 + N_OUT])
            pair.s2.setReal(list(range(24)), list(x))
            a = np.array(pair.s2.getReal(list(range(201, 262))))
            assert a.tobytes() == y.tobytes(), k
            assert values[-2:] == [pair.s2.getInteger([262])[0], 0]
            pair.do2(pair.s2.component, t, 0.001 + 0.004 * (k % 3), 1)
    finally:
        pair.free()


@pytest.mark.parametrize("name", AWKWARD)
def test_c_host_without_environment_from_awkward_folders(host3, fmu3, md3, dir3, tmp_path, name):
    _check_host3(_run_host3(host3, fmu3, md3, tmp_path, name), dir3, md3)


def test_c_host_under_valgrind(host3, fmu3, md3, dir3, tmp_path):
    valgrind = require("valgrind")[0]
    proc = _run_host3(host3, fmu3, md3, tmp_path, "Grüße (1)",
                      prefix=(valgrind, "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=all",
                              "--track-origins=yes", "-q"))
    _check_host3(proc, dir3, md3)
