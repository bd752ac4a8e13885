"""The result table (stewart_core.results.RESULT_FIELDS) drives the result tuple, the kernel's
generated sk_result and the offsets through which Python reads the kernel's buffer: each of these
is checked here against an independent source (the C compiler's offsetof, the Python reference)."""

from __future__ import annotations

import shutil
import subprocess
from collections import namedtuple
from pathlib import Path

import numpy as np
import pytest
from system_tools import require

import stewart_core as sc
from stewart_core import kernel
from stewart_core.kernel import layout, result_struct
from stewart_core.results import RESULT_FIELDS, ResultField

NAMES = [f.name for f in RESULT_FIELDS]


def moving_samples(params, n: int, seed: int = 3):
    """Poses near home with random rates, accelerations and wrench: every field takes values that
    differ from every other field's (so a field read at another's offset cannot pass)."""
    rng = np.random.default_rng(seed)
    poses = params.home_pose + rng.uniform(-0.03, 0.03, (n, 6))
    return (poses, rng.uniform(-0.5, 0.5, (n, 6)), rng.uniform(-3.0, 3.0, (n, 6)), rng.uniform(-50, 50, (n, 3)),
            rng.uniform(-5, 5, (n, 3)))


# ---------------------------------------------------------------------------------------------
# the tuple


def test_result_tuple_has_the_tables_fields_shapes_and_documentation():
    assert list(sc.InverseDynamicsResult._fields) == NAMES
    doc = sc.InverseDynamicsResult.__doc__
    for f in RESULT_FIELDS:
        assert f"``{f.name}`` {f.shape}" in doc and f.description in doc
    p = sc.builtin_params("reference")
    poses, dots, ddots, fe, me = moving_samples(p, 4)
    for backend in ("c", "python"):
        one = sc.inverse_dynamics(p, poses[0], dots[0], ddots[0], fe[0], me[0], backend=backend)
        batch = sc.inverse_dynamics_batch(p, poses, dots, ddots, fe, me, backend=backend)
        for f, a, b in zip(RESULT_FIELDS, one, batch, strict=True):
            assert np.shape(a) == f.shape and np.shape(b) == (4, *f.shape), (backend, f.name)
            if not f.shape:
                assert type(a) is (int if f.dtype == "int32" else float), (backend, f.name)


# ---------------------------------------------------------------------------------------------
# Python's view of the kernel's buffer


def assert_same_fields(c, py, what: str):
    for f, a, b in zip(RESULT_FIELDS, c, py, strict=True):
        if f.dtype == "int32":
            np.testing.assert_array_equal(a, b, err_msg=f"{what}: {f.name}")
        else:
            np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11 * np.max(np.abs(b)), err_msg=f"{what}: {f.name}")


def test_every_field_of_the_kernels_buffer_is_read_at_its_own_offset():
    """All three ways of reading sk_result (evaluate_result's C-built views, single_result on one
    struct, batch_result on rows of them) give the reference's value of every field."""
    p = sc.builtin_params("reference")
    poses, dots, ddots, fe, me = moving_samples(p, 6)
    ref = sc.inverse_dynamics_batch(p, poses, dots, ddots, fe, me, backend="python")
    # the samples discriminate: no two fields of the same shape hold the same values
    for i, f in enumerate(RESULT_FIELDS):
        for g, b in zip(RESULT_FIELDS[i + 1:], ref[i + 1:], strict=True):
            if f.shape == g.shape and f.dtype == g.dtype == "float64":
                assert not np.allclose(ref[i], b, rtol=1e-6), (f.name, g.name)
    assert_same_fields(sc.inverse_dynamics_batch(p, poses, dots, ddots, fe, me), ref, "batch_result")
    model = kernel.model(p, "full")
    for s in range(len(poses)):
        one = sc.results.first_sample(sc.InverseDynamicsResult(*(np.asarray(v)[s:s + 1] for v in ref)))
        assert_same_fields(sc.inverse_dynamics(p, poses[s], dots[s], ddots[s], fe[s], me[s]), one,
                           f"evaluate_result, sample {s}")
        block = kernel.new_result_block()
        kernel.evaluate(model, poses[s], dots[s], ddots[s], fe[s], me[s], block)
        assert_same_fields(kernel.single_result(block), one, f"single_result, sample {s}")


def test_the_compiled_struct_is_the_tables_layout():
    """offsetof/sizeof of the compiled sk_result (exported by the extension) == the Python layout."""
    mod = kernel.load()
    assert [name for name, *_ in mod.RESULT_FIELDS] == NAMES
    assert {n: (o, d, tuple(s)) for n, o, d, s in mod.RESULT_FIELDS} == result_struct.RESULT_LAYOUT
    assert kernel.layout_mismatch(mod) is None
    # independently: four (6,) arrays, three (6, 3), then the condition number and the status
    # (a row added to RESULT_FIELDS updates these counts)
    assert result_struct.RESULT_LAYOUT["joint_force_N"][0] == 4 * 6 * 8
    assert result_struct.RESULT_LAYOUT["status"][0] == (4 * 6 + 3 * 18 + 1) * 8


def test_an_extension_built_for_another_layout_is_refused_naming_the_field():
    fields = list(kernel.load().RESULT_FIELDS)
    k = NAMES.index("leg_rate_m_s")
    name, offset, dtype, shape = fields[k]
    fields[k] = (name, offset + 8, dtype, shape)
    stale = type("StaleModule", (), {"RESULT_FIELDS": tuple(fields), "RESULT_BYTES": result_struct.RESULT_BYTES})
    message = kernel.layout_mismatch(stale)
    assert message is not None and "fields that differ: leg_rate_m_s)" in message and "rebuild" in message


def test_the_c_binding_refuses_a_result_type_with_other_fields():
    other = namedtuple("Other", [*NAMES[:-2], "status", "jacobian_cond"])
    with pytest.raises(TypeError, match="_fields are not sk_result's"):
        kernel.load().bind_result(np.empty, other)
    p = sc.builtin_params("reference")   # the binding in use is unchanged
    assert type(sc.inverse_dynamics(p, p.home_pose, [0] * 6, [0] * 6)) is sc.InverseDynamicsResult


# ---------------------------------------------------------------------------------------------
# the generator


def test_a_changed_result_table_makes_the_result_header_stale(monkeypatch):
    extra = ResultField("leg_power_W", True, 1, "W", "", "actuator power")
    monkeypatch.setattr(layout, "RESULT_FIELDS", RESULT_FIELDS[:4] + (extra,) + RESULT_FIELDS[4:])
    assert layout.is_stale(layout.RESULT_HEADER_PATH)
    assert layout.stale_headers() == [layout.RESULT_HEADER_PATH]
    assert "double leg_power_W[SK_N_LEGS];" in layout.render_result()


def test_the_generator_rejects_an_integer_array():
    with pytest.raises(ValueError, match="leg_flags: an int32 field must be a scalar"):
        result_struct.result_members((ResultField("leg_flags", True, 1, "", "", "x", dtype="int32"),))


#: A table in an awkward order: a (3,) vector, the int32 status, then a per-leg vector (must start
#: on a whole row of 3 doubles: padding), a scalar, a per-leg scalar.
ODD_TABLE = (
    ResultField("wrench_N", False, 3, "N", "", "a 3-vector"),
    ResultField("status", False, 1, "", "", "flags", dtype="int32"),
    ResultField("joint_force_N", True, 3, "N", "", "per-leg vectors"),
    ResultField("jacobian_cond", False, 1, "1", "", "a scalar"),
    ResultField("leg_length_m", True, 1, "m", "", "per-leg scalars"),
)


@pytest.mark.parametrize("table", [RESULT_FIELDS, ODD_TABLE], ids=["shipped", "odd"])
def test_the_generated_struct_has_the_python_offsets_in_c(table, tmp_path, monkeypatch):
    """The C compiler's offsetof/sizeof of the generated sk_result == what Python computes, also for
    a table that needs padding; the padding macro zeroes exactly the padding bytes."""
    cc = require("cc")
    monkeypatch.setattr(layout, "RESULT_FIELDS", table)
    members, size = result_struct.result_members(table)
    shutil.copyfile(layout.HEADER_PATH, tmp_path / layout.HEADER_PATH.name)
    (tmp_path / "sk_result_layout.h").write_text(layout.render_result())
    prints = "".join(f'    printf("{m.name} %zu %zu\\n", offsetof(sk_result, {m.name}), sizeof r.{m.name});\n'
                     for m in members)
    (tmp_path / "probe.c").write_text(
        '#include <stddef.h>\n#include <stdio.h>\n#include <string.h>\n#include "sk_result_layout.h"\n'
        "int main(void) {\n    sk_result r;\n    unsigned char *b = (unsigned char *)&r;\n    size_t i, ones = 0;\n"
        f'{prints}    printf("size %zu\\n", sizeof r);\n'
        "    memset(&r, 0xff, sizeof r);\n    SK_RESULT_ZERO_PADDING(&r);\n"
        "    for (i = 0; i < sizeof r; ++i) ones += b[i] == 0xff;\n"
        '    printf("set %zu\\n", ones);\n    return 0;\n}\n')
    exe = tmp_path / "probe"
    out = subprocess.run([*cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-o", str(exe),
                          str(tmp_path / "probe.c")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = dict(line.split(" ", 1) for line in subprocess.run([str(exe)], capture_output=True, text=True,
                                                             timeout=60).stdout.splitlines())
    elem = {"double": 8, "int32_t": 4}
    for m in members:
        assert got[m.name] == f"{m.offset} {m.count * elem[m.ctype]}", m.name
    assert int(got["size"]) == size and size % 8 == 0
    assert int(got["set"]) == sum(m.count * elem[m.ctype] for m in members if m.field is not None)
    for m in members:   # a per-leg vector on whole rows of 3 doubles (the C binding's views rely on it)
        if m.field is not None and len(m.field.shape) == 2:
            assert m.offset % (8 * m.field.shape[1]) == 0, m.name
    if table is ODD_TABLE:
        assert any(m.field is None for m in members[:-1]), "the odd table needs inner padding"


def test_generated_header_documents_every_field():
    text = Path(layout.RESULT_HEADER_PATH).read_text()
    for f in RESULT_FIELDS:
        assert f" {f.name}" in text and f.description in text
