"""The C interface agrees with the Python side: generated layout, constants, result layout,
parameter validation messages, and the build/loading of the compiled module."""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from system_tools import require

import stewart_core as sc
from stewart_core import kernel
from stewart_core.kernel import layout

HEADER = kernel.KERNEL_DIR / "stewart_kernel.h"
SOURCES = ("stewart_kernel.c", "sk_params.c", "sk_jacobian.c")


def header_defines(path: Path) -> dict[str, str]:
    return dict(re.findall(r"^#define (SK_\w+) +(\S+)", path.read_text(), flags=re.M))


# ---------------------------------------------------------------------------------------------
# layout and constants


def _numbers_in_platform_file(name: str) -> int:
    """How many numbers a shipped platform file gives, read with tomllib alone (a symmetric inertia
    matrix gives its 6 independent entries): the parameter count, independently of PARAM_SPECS."""
    import tomllib

    def count(value) -> int:
        if isinstance(value, dict):
            return sum(count(v) for k, v in value.items() if k not in ("name", "description"))
        if isinstance(value, list) and value and isinstance(value[0], list):   # a 3 x 3 symmetric matrix
            return len(value) * (len(value) + 1) // 2
        if isinstance(value, list):
            return sum(count(v) for v in value)
        return 1 if isinstance(value, int | float) else 0

    return count(tomllib.loads((Path(sc.__file__).parent / "platforms" / name).read_text()))


def test_committed_generated_headers_are_up_to_date():
    assert set(layout.HEADERS) == {"sk_param_layout.h", "sk_result_layout.h"}
    assert layout.stale_headers() == [], "stale: run `python -m stewart_core.kernel.layout`"
    assert not layout.is_stale() and not layout.is_stale(layout.RESULT_HEADER_PATH)


def test_layout_header_names_every_parameter_in_param_specs_order():
    text = layout.HEADER_PATH.read_text()
    names = re.findall(r'^    "([^"]+)",$', text, flags=re.M)
    assert names == [s.name for s in sc.PARAM_SPECS]
    defines = header_defines(layout.HEADER_PATH)
    assert int(defines["SK_N_PARAMS"]) == len(sc.PARAM_SPECS) == _numbers_in_platform_file("reference.toml")
    stride = int(defines["SK_LEG_STRIDE"])
    index = {s.name: k for k, s in enumerate(sc.PARAM_SPECS)}
    assert index["leg[4].upper.inertia.xz"] == 3 * stride + int(defines["SK_LEG_UPPER_INERTIA_XZ"])
    assert index["home.yaw"] == int(defines["SK_P_HOME_YAW"])
    assert index["friction.spherical"] == int(defines["SK_P_FRICTION_SPHERICAL"])
    assert kernel.load().PARAM_NAMES == tuple(names)   # the compiled names are those of the header


def test_a_changed_param_order_makes_the_layout_stale(monkeypatch):
    specs = list(sc.PARAM_SPECS)
    specs[150], specs[151] = specs[151], specs[150]
    monkeypatch.setattr(layout, "PARAM_SPECS", tuple(specs))
    assert layout.is_stale()


def test_status_variant_and_threshold_constants_match_the_header():
    """The generated header carries the vocabulary's values (a hand-kept copy would fail here)."""
    d = header_defines(layout.HEADER_PATH)
    for flag in sc.Status:
        assert int(d[f"SK_STATUS_{flag.name}"]) == int(flag)
    assert float(d["SK_UJOINT_MIN_SIN"]) == sc.UJOINT_MIN_SIN
    assert float(d["SK_UJOINT_DEGENERATE_SIN"]) == sc.UJOINT_DEGENERATE_SIN
    assert float(d["SK_JACOBIAN_MAX_COND"]) == sc.JACOBIAN_MAX_COND
    from stewart_core import vocabulary
    for name, value, _ in vocabulary.C_THRESHOLDS:   # the parameter checks' tolerances too
        assert float(d[f"SK_{name}"]) == value == getattr(vocabulary, name)
    assert not re.search(r"#define \w*(TOL|RTOL|_M|_SIN)\b", (kernel.KERNEL_DIR / "sk_params.c").read_text()), \
        "sk_params.c keeps its own copy of a tolerance"
    text = layout.HEADER_PATH.read_text()
    assert not re.search(r"#define SK_(STATUS|UJOINT|JACOBIAN)|SK_VARIANT_FULL", HEADER.read_text()), \
        "stewart_kernel.h keeps its own copy of the vocabulary"
    for variant, code in sc.results.VARIANT_CODES.items():
        assert re.search(rf"SK_VARIANT_{variant.name} = {code}\b", text)
    # the struct holds every field of the table: doubles, then the int32 status padded to 8 bytes
    fields = sc.results.RESULT_FIELDS
    doubles = sum((sc.N_LEGS if f.per_leg else 1) * f.components for f in fields if f.dtype == "float64")
    int32s = sum((sc.N_LEGS if f.per_leg else 1) * f.components for f in fields if f.dtype == "int32")
    assert kernel.load().RESULT_BYTES == 8 * kernel.RESULT_DOUBLES == 8 * doubles + 8 * ((4 * int32s + 7) // 8)


def test_result_block_layout_matches_the_struct():
    """Fill one sk_result through the kernel and check some fields land where single_result reads
    them (field-by-field against the reference: tests/test_results_layout.py)."""
    p = sc.builtin_params("reference")
    block = kernel.new_result_block()
    block[:] = 7.0   # the padding must be written (zeroed) by the kernel
    status = kernel.evaluate(kernel.model(p, "full"), p.home_pose, [0.0] * 6, [0.0] * 6, (0, 0, 0), (0, 0, 0), block)
    res = kernel.single_result(block)
    lengths, _ = sc.leg_vectors(p, p.home_pose)
    np.testing.assert_allclose(res.leg_length_m, lengths, rtol=1e-15)
    np.testing.assert_allclose(res.leg_rate_m_s, 0.0, atol=1e-15)
    np.testing.assert_allclose(res.platform_joints_m, p.home_pose[:3] + p.platform_joints_m @
                               sc.rotation_matrix(*p.home_pose[3:]).T, atol=1e-15)
    assert block.view(np.int32)[158] == status == res.status == 0 and block.view(np.int32)[159] == 0


# ---------------------------------------------------------------------------------------------
# parameter validation: C (sk_params.c) == Python (make_params)


def flat_reference() -> dict[str, float]:
    return sc.flatten_params(sc.builtin_params("reference"))


def _set(**values):
    return lambda flat: flat | values


def _coincident(label):
    def make(flat):
        for ax in "xyz":
            flat[f"leg[5].{label}.{ax}"] = flat[f"leg[2].{label}.{ax}"]
        return flat
    return make


def _parallel_axis(flat):
    p = sc.builtin_params("reference")
    n = sc.leg_vectors(p, p.home_pose)[1][3]
    for j, ax in enumerate("xyz"):
        flat[f"leg[4].base_axis.{ax}"] = float(n[j])
    return flat


BAD_PARAMS = {
    "platform mass negative": _set(**{"platform.mass": -5.0}),
    "lower mass zero": _set(**{"leg[3].lower.mass": 0.0}),
    "upper com negative": _set(**{"leg[2].upper.com_distance": -0.1}),
    "nan": _set(**{"leg[6].upper.inertia.yz": math.nan}),
    "inf": _set(**{"gravity.y": -math.inf}),
    "axis not unit": _set(**{"leg[1].base_axis.x": 0.5}),
    "coincident base joints": _coincident("base_joint"),
    "coincident platform joints": _coincident("platform_joint"),
    "inertia not positive definite": _set(**{"leg[4].lower.inertia.xx": -1.0}),
    "triangle inequality": _set(**{"platform.inertia.xx": 1.0, "platform.inertia.yy": 1.0,
                                   "platform.inertia.zz": 3.0, "platform.inertia.xy": 0.0,
                                   "platform.inertia.xz": 0.0, "platform.inertia.yz": 0.0}),
    "friction negative": _set(**{"friction.spherical": -0.25}),
    "stroke min zero": _set(**{"stroke.min_length": 0.0}),
    "stroke max below min": _set(**{"stroke.max_length": 0.1}),
    "com beyond stroke": _set(**{"leg[5].lower.com_distance": 7.5}),
    "home out of stroke": _set(**{"home.z": 3.0}),
    "axis parallel to leg at home": _parallel_axis,
}
# every lower bound of the parameter table, on every leg: a bound added to params.FIELDS without its
# check in sk_params.c fails here (base_axis's [-1, 1] is the unit-vector rule, tested above)
BAD_PARAMS.update({
    f"bound {s.name}": _set(**{s.name: s.min if s.min_exclusive else s.min - 1.0})
    for s in sc.PARAM_SPECS if s.min is not None and ".base_axis." not in s.name})


def normalized(message: str) -> str:
    """The message with numbers replaced by # and spaces removed."""
    return re.sub(r"\s+", "", re.sub(r"-?(\d+\.?\d*|\.\d+)(e[+-]?\d+)?|nan|inf", "#", message))


def assert_same_verdict(flat: dict[str, float]) -> None:
    """Python (unflatten_params -> make_params) and C (sk_params_validate) accept ``flat`` both, or
    refuse it both with the same message: the very same text, but for the principal moments of an
    inertia (numpy's and the kernel's eigenvalue solvers differ in the last digits)."""
    try:
        sc.unflatten_params(flat)
        py_message, py_field = "", None
    except sc.ParameterError as exc:
        py_message, py_field = str(exc), exc.field
    index, c_message = kernel.validate([flat[s.name] for s in sc.PARAM_SPECS])
    assert (index >= 0) == bool(py_message), (c_message, py_message)
    if not py_message:
        return
    c_field = re.match(r"invalid parameter (\S+) = ", c_message).group(1)
    assert c_field == py_field and sc.PARAM_SPECS[index].name.startswith(c_field), (c_message, py_message)
    if "principal moments" in py_message:
        assert normalized(c_message) == normalized(py_message), (c_message, py_message)
    else:
        assert c_message == py_message


@pytest.mark.parametrize("case", list(BAD_PARAMS))
def test_c_validation_names_the_same_field_with_the_same_message_as_make_params(case):
    flat = BAD_PARAMS[case](flat_reference())
    with pytest.raises(sc.ParameterError):
        sc.unflatten_params(flat)
    assert_same_verdict(flat)


#: values a parameter gets in the random sets: the reference's scaled, signs flipped, zero, huge,
#: tiny, non-finite -- in and out of every rule
_FACTORS = (1.0, -1.0, 0.0, 0.5, 2.0, 1.001, 1e-9, 30.0, 1e300, math.nan, math.inf)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(changes=st.lists(st.tuples(st.integers(0, len(sc.PARAM_SPECS) - 1), st.sampled_from(_FACTORS),
                                  st.floats(-2.0, 2.0)), min_size=1, max_size=4))
def test_python_and_c_refuse_the_same_random_parameter_sets_with_the_same_message(changes):
    flat = flat_reference()
    names = [s.name for s in sc.PARAM_SPECS]
    for index, factor, offset in changes:
        value = flat[names[index]]
        flat[names[index]] = value * factor if factor != 1.0 else value + 0.05 * offset
    assert_same_verdict(flat)


def test_sk_params_c_holds_no_rule_of_its_own():
    """Every message text is generated (SK_RULE_*, sk_checks): none is written in sk_params.c,
    and every check of the table is in the generated list, in make_params' order."""
    from stewart_core import params, vocabulary

    text = re.sub(r"/\*.*?\*/", "", (kernel.KERNEL_DIR / "sk_params.c").read_text(), flags=re.S)   # code only
    for message in (*vocabulary.PARAM_RULES.values(), *(f.reason for f in params.FIELDS if f.reason)):
        assert message not in text, message
    header = layout.HEADER_PATH.read_text()
    listed = re.findall(r'^    \{SK_CHECK_(\w+), (\d+), "([^"]+)"', header, flags=re.M)
    assert [(k.lower(), int(i), f) for k, i, f in listed] == [(c.kind, c.index, c.field) for c in params.CHECKS]
    bounded = {s.name for s in sc.PARAM_SPECS if s.min is not None and ".base_axis." not in s.name
               and s.name != "stroke.max_length"}       # base_axis: the unit rule; stroke.max: stroke order
    assert {c.field for c in params.CHECKS if c.kind == "bound"} == bounded
    # the kinds of check are the only code: each one case of sk_params.c's switch
    assert sorted(re.findall(r"case SK_CHECK_(\w+):", text)) == sorted(k.upper() for k in params.RULE_KINDS)


def test_c_validation_accepts_the_shipped_platforms_and_rejects_a_bad_variant():
    for name in sc.BUILTIN_PLATFORMS:
        flat = sc.flatten_params(sc.builtin_params(name))
        assert kernel.validate([flat[s.name] for s in sc.PARAM_SPECS]) == (-1, "")
    flat = flat_reference()
    with pytest.raises(ValueError, match="invalid parameter variant = 3"):
        kernel.load().Model([flat[s.name] for s in sc.PARAM_SPECS], 3)


def test_c_prints_scalars_like_python_repr():
    """The repr emulation of sk_params.c on awkward values (through the mass message)."""
    flat = flat_reference()
    for value in (-5.0, -0.1, -1e-05, -1.5e-07, -123456789.0, -1e16, -1.2345678901234567e+300, -2.5e-300, -0.0):
        flat["platform.mass"] = value
        _, message = kernel.validate([flat[s.name] for s in sc.PARAM_SPECS])
        assert message == f"invalid parameter platform.mass = {value!r}: mass must be positive"


# ---------------------------------------------------------------------------------------------
# build and loading


def _compile(cmd: list[str], tmp_path: Path) -> None:
    for src in SOURCES:
        out = subprocess.run([*cmd, "-c", str(kernel.KERNEL_DIR / src), "-o", str(tmp_path / (src + ".o"))],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0 and not out.stderr.strip(), f"{' '.join(cmd)} {src}:\n{out.stderr}"


def test_kernel_compiles_warning_free_as_c99_with_cc(tmp_path):
    _compile([*require("cc"), "-std=c99", "-pedantic", "-Wall", "-Wextra", "-O2"], tmp_path)


def test_kernel_compiles_warning_free_for_windows_with_zig(tmp_path):
    import ziglang  # noqa: F401 -- a [test] dependency (via [cross]): missing, the test fails
    _compile([sys.executable, "-m", "ziglang", "cc", "-target", "x86_64-windows-gnu", "-std=c99", "-Wall", "-Wextra",
              "-O2"], tmp_path)


def _copy_package(tmp_path: Path) -> Path:
    dest = tmp_path / "stewart_core"
    shutil.copytree(Path(sc.__file__).parent, dest, ignore=shutil.ignore_patterns("_kernel*.so", "_kernel*.pyd",
                                                                                   "__pycache__"))
    return dest


def _run(tmp_path: Path, code: str) -> subprocess.CompletedProcess:
    env = os.environ | {"PYTHONPATH": str(tmp_path)}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
                          cwd=tmp_path)


CALL = ("import stewart_core as sc; p = sc.builtin_params('reference'); print(sc.__file__); "
        "print(sc.inverse_dynamics(p, p.home_pose, [0]*6, [0]*6, backend='python').status); "
        "sc.inverse_dynamics(p, p.home_pose, [0]*6, [0]*6)")


def test_missing_compiled_kernel_is_a_clear_error_naming_the_file(tmp_path):
    pkg = _copy_package(tmp_path)
    out = _run(tmp_path, CALL)
    assert out.stdout.splitlines()[0].startswith(str(pkg))          # the copy, not the repository
    assert out.stdout.splitlines()[1] == "0"                        # the reference still works
    assert out.returncode != 0 and "KernelLoadError" in out.stderr
    assert str(pkg / "kernel" / kernel.EXTENSION_PATH.name) in out.stderr
    assert "pip install -e ." in out.stderr and "backend='python'" in out.stderr


def test_broken_compiled_kernel_is_a_clear_error_naming_the_file(tmp_path):
    pkg = _copy_package(tmp_path)
    (pkg / "kernel" / kernel.EXTENSION_PATH.name).write_bytes(b"not a shared library")
    out = _run(tmp_path, CALL)
    assert out.returncode != 0 and "KernelLoadError" in out.stderr
    assert str(pkg / "kernel" / kernel.EXTENSION_PATH.name) in out.stderr


def test_a_changed_vocabulary_makes_the_layout_stale(monkeypatch):
    """Changing a status text, a variant or a threshold in vocabulary.py requires regenerating the header."""
    from stewart_core import vocabulary
    flags = list(vocabulary.STATUS_FLAGS)
    flags[0] = flags[0]._replace(bit=32)
    monkeypatch.setattr(vocabulary, "STATUS_FLAGS", tuple(flags))
    assert layout.is_stale()
    monkeypatch.undo()
    assert not layout.is_stale()
    monkeypatch.setattr(vocabulary, "C_THRESHOLDS", (("UJOINT_MIN_SIN", 0.03, "x"),) + vocabulary.C_THRESHOLDS[1:])
    assert layout.is_stale()


def test_enums_are_the_vocabulary():
    """Status and Variant are built from vocabulary.py, and a variant's code is its index (the FMU's
    Integer `variant` parameter and SK_VARIANT_* use the code; the slaves index VARIANTS by it)."""
    from stewart_core import vocabulary
    assert [(f.name, int(f)) for f in sc.Status if f] == [(f.name, f.bit) for f in vocabulary.STATUS_FLAGS]
    assert [v.code for v in vocabulary.VARIANTS] == list(range(len(vocabulary.VARIANTS)))
    assert [v.value for v in sc.Variant] == [v.name for v in vocabulary.VARIANTS]
    assert {v: c for v, c in sc.results.VARIANT_CODES.items()} == {sc.Variant(v.name): v.code
                                                                   for v in vocabulary.VARIANTS}
    assert vocabulary.status_text(sc.Status.STROKE_LIMIT | sc.Status.NON_FINITE) == \
        "leg length outside the stroke; non-finite result"


def test_status_labels_name_every_flag():
    from stewart_core import vocabulary
    assert vocabulary.status_labels(0) == "ok"
    assert vocabulary.status_labels(sc.Status.NEAR_SINGULAR | sc.Status.NON_FINITE) == \
        "near singular + non-finite result"
    assert all(vocabulary.status_labels(f.bit) == f.label for f in vocabulary.STATUS_FLAGS)
