"""Parameter model: validation names the bad field and value; TOML and flat forms round-trip."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import stewart_core as sc


def fields_of(p: sc.PlatformParams) -> dict:
    return {f.name: getattr(p, f.name) for f in dataclasses.fields(p) if f.init}


def with_part(p, which: str, leg: int, **changes):
    parts = list(getattr(p, which))
    parts[leg] = dataclasses.replace(parts[leg], **changes)
    return {which: parts}


@pytest.mark.parametrize("name", sc.BUILTIN_PLATFORMS)
def test_builtin_platforms_load_and_are_valid(name):
    p = sc.builtin_params(name)
    lengths, _ = sc.leg_vectors(p, p.home_pose)
    assert np.all((lengths >= p.stroke_min_m) & (lengths <= p.stroke_max_m))
    assert p.description


def test_irregular_platform_is_irregular():
    p = sc.builtin_params("irregular")
    radii = np.linalg.norm(p.base_joints_m[:, :2], axis=1)
    assert np.ptp(radii) > 0.05
    assert np.ptp(p.base_axes[:, 2]) > 0.05          # tilted, non-parallel axes
    assert abs(p.lower[0].inertia_kg_m2[0, 1]) > 0    # full inertia tensors
    assert len({part.mass_kg for part in p.lower}) == 6


def test_toml_round_trip(tmp_path, platform):
    path = tmp_path / "p.toml"
    sc.save_params(platform, path)
    back = sc.load_params(path)
    assert sc.flatten_params(back) == sc.flatten_params(platform)
    assert back.name == platform.name


def test_flat_round_trip_and_specs_cover_every_value(platform):
    flat = sc.flatten_params(platform)
    assert list(flat) == [s.name for s in sc.PARAM_SPECS]
    assert all(s.unit and s.description for s in sc.PARAM_SPECS)
    back = sc.unflatten_params(flat)
    assert sc.flatten_params(back) == flat


@pytest.mark.parametrize(
    ("change", "field", "needle"),
    [
        (lambda p: {"platform_mass_kg": -5.0}, "platform.mass", "-5.0"),
        (lambda p: with_part(p, "lower", 2, mass_kg=0.0), "leg[3].lower.mass", "0.0"),
        (lambda p: with_part(p, "upper", 4, inertia_kg_m2=np.diag([1.0, 1.0, -0.1])), "leg[5].upper.inertia",
         "positive definite"),
        (lambda p: with_part(p, "upper", 0, inertia_kg_m2=np.diag([0.1, 0.1, 0.5])), "leg[1].upper.inertia",
         "triangle"),
        (lambda p: with_part(p, "lower", 1, inertia_kg_m2=np.array([[1, 0.2, 0], [0, 1, 0], [0, 0, 1.0]])),
         "leg[2].lower.inertia", "symmetric"),
        (lambda p: {"platform_inertia_kg_m2": np.diag([1.0, 1.0, 3.0])}, "platform.inertia", "triangle"),
        (lambda p: {"base_axes": np.vstack([p.base_axes[:3], [[1.0, 1.0, 0.0]], p.base_axes[4:]])},
         "leg[4].base_axis", "unit"),
        (lambda p: {"base_joints_m": np.vstack([p.base_joints_m[:5], p.base_joints_m[:1]])}, "leg[6].base_joint",
         "coincides with leg[1]"),
        (lambda p: {"platform_joints_m": np.vstack([p.platform_joints_m[:2], p.platform_joints_m[1:2],
                                                    p.platform_joints_m[3:]])},
         "leg[3].platform_joint", "coincides with leg[2]"),
        (lambda p: {"home_pose": np.array([0, 0, 2.0, 0, 0, 0])}, "home", "outside the stroke"),
        (lambda p: {"stroke_max_m": 0.5}, "stroke.max_length", "0.5"),
        (lambda p: {"friction_prismatic_N_s_m": -1.0}, "friction.prismatic", "-1.0"),
        (lambda p: {"gravity_m_s2": [0, 0, float("nan")]}, "gravity", "finite"),
    ],
)
def test_validation_names_field_and_value(change, field, needle):
    base = sc.builtin_params("reference")
    values = fields_of(base)
    values.update(change(base))
    with pytest.raises(sc.ParameterError) as info:
        sc.make_params(**values)
    assert info.value.field == field
    assert field in str(info.value)
    assert needle in str(info.value)


def test_degenerate_axis_along_leg_is_rejected():
    base = sc.builtin_params("reference")
    _, n = sc.leg_vectors(base, base.home_pose)
    axes = base.base_axes.copy()
    axes[2] = n[2]
    with pytest.raises(sc.ParameterError, match=r"leg\[3\]\.base_axis.*singularity"):
        base.replace(base_axes=axes)


def test_load_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[platform\n")
    with pytest.raises(sc.ParameterError, match="bad.toml.*not valid TOML|not valid TOML"):
        sc.load_params(bad)
    with pytest.raises(sc.ParameterError, match="no such parameter file"):
        sc.load_params(tmp_path / "missing.toml")
    # not text, or not a file: a ParameterError naming the file, not a UnicodeDecodeError or an OSError
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"name = 'x'\n\xd0\x00\xff")
    with pytest.raises(sc.ParameterError, match=r"binary.toml.*not a UTF-8 text file \(byte 11\)"):
        sc.load_params(binary)
    with pytest.raises(sc.ParameterError, match=r"cannot read it: Is a directory"):
        sc.load_params(tmp_path)
    # a value where a table belongs: named where it is, not a TypeError
    flat = tmp_path / "flat.toml"
    reference = (Path(sc.__file__).parent / "platforms" / "reference.toml").read_text()
    flat.write_text(reference.replace("[platform]", "platform = 5\n[x]", 1))   # top-level key, then a table
    with pytest.raises(sc.ParameterError, match=r"platform = 5: must be a table holding 'mass_kg' \(in .*flat.toml\)"):
        sc.load_params(flat)
    numbered = tmp_path / "numbered.toml"
    numbered.write_text(reference.replace('name = "reference"', "name = 5", 1))
    with pytest.raises(sc.ParameterError, match=r"name = 5: must be a text \(a TOML string\) \(in .*numbered.toml\)"):
        sc.load_params(numbered)
    # a valid document with one wrong value: the message names field, value and file
    good = tmp_path / "good.toml"
    sc.save_params(sc.builtin_params("reference"), good)
    text = good.read_text().replace("mass_kg = 80.0", "mass_kg = -80.0")
    good.write_text(text)
    with pytest.raises(sc.ParameterError) as info:
        sc.load_params(good)
    assert info.value.field == "platform.mass" and "-80.0" in str(info.value) and "good.toml" in str(info.value)


def test_missing_toml_field_is_named(tmp_path):
    doc = tmp_path / "m.toml"
    sc.save_params(sc.builtin_params("reference"), doc)
    doc.write_text(doc.read_text().replace("prismatic_N_s_per_m", "prismatic_typo"))
    with pytest.raises(sc.ParameterError, match=r"friction\.prismatic_N_s_per_m.*missing"):
        sc.load_params(doc)


REFERENCE_TOML = (Path(sc.__file__).parent / "platforms" / "reference.toml").read_text()


@pytest.mark.parametrize("edit, pattern", [
    # a key no field has, at the top or in a table: the run would use a value the user did not write
    (("[platform]", "colour = 'red'\n[platform]"), r"colour = 'red': unknown key \(the top level .* home_pose\)"),
    (("mass_kg = 80.0", "mass_kg = 80.0\nmas_kg = 90.0"), r"platform.mas_kg = 90.0: unknown key \(platform .*mass_kg"),
    (("[friction]", "[friction]\nviscous = 1.0"), r"friction.viscous = 1.0: unknown key"),
    (("[[legs]]  # leg 1", "[colours]\nbase = 1\n[[legs]]  # leg 1"), r"colours = \{'base': 1\}: unknown key"),
    (("com_distance_m = 0.2", "com_distance_m = 0.2\ncom_m = 0.1"), r"leg\[1\].lower.com_m = 0.1: unknown key"),
    (("platform_joint_m = [0.234196, -0.260101, 0.0]", "platform_joint_m = [0.234196, -0.260101, 0.0]\nspring = 3"),
     r"leg\[1\].spring = 3: unknown key \(leg\[1\] of a platform file may hold only base_joint_m"),
    # a boolean or a text where a number belongs (float() would take true as 1.0 and "80" as 80.0)
    (("mass_kg = 80.0", "mass_kg = true"), r"platform.mass = True: must be a number, not a boolean"),
    (("mass_kg = 80.0", "mass_kg = '80'"), r"platform.mass = '80': must be a number, not a text"),
    (("com_m = [0.0, 0.0, 0.05]", "com_m = [0.0, false, 0.05]"),
     r"platform.com = \[0.0, False, 0.05\]: must hold numbers"),
    (("gravity_m_s2 = [0.0, 0.0, -9.81]", "gravity_m_s2 = [0.0, 0.0, '-9.81']"),
     r"gravity = .*must hold numbers, not a text"),
    (("base_joint_m = [0.586889, -0.124747, 0.0]", "base_joint_m = [0.586889, true, 0.0]"),
     r"leg\[1\].base_joint = \[0.586889, True, 0.0\]: must hold numbers, not a boolean"),
    (("mass_kg = 4.0", "mass_kg = true"), r"leg\[1\].lower.mass = True: must be a number, not a boolean"),
    (("min_length_m = 0.68", "min_length_m = '0.68'"), r"stroke.min_length = '0.68': must be a number, not a text"),
])
def test_unknown_keys_and_wrong_types_are_errors_naming_the_key(tmp_path, edit, pattern):
    path = tmp_path / "p.toml"
    old, new = edit
    assert old in REFERENCE_TOML
    path.write_text(REFERENCE_TOML.replace(old, new, 1))
    with pytest.raises(sc.ParameterError, match=pattern) as info:
        sc.load_params(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value) and len(str(info.value)) < 400


def test_the_keys_a_platform_file_may_hold_are_those_of_the_parameter_table():
    from stewart_core import params as P

    doc = P.params_to_dict(sc.builtin_params("reference"))

    def keys(table, where=""):
        for k, v in table.items():
            yield f"{where}{k}"
            if isinstance(v, dict):
                yield from keys(v, f"{where}{k}.")

    assert set(keys(P._DOC_KEYS)) == set(keys(doc)) and set(keys(P._LEG_KEYS)) == set(keys(doc["legs"][0]))


# ---------------------------------------------------------------------------------------------
# value equality, the one parameter table, the TOML layout, the import graph


def test_params_compare_by_value_and_hash_alike():
    a = sc.builtin_params("reference")
    b = sc.load_params(Path(sc.__file__).parent / "platforms" / "reference.toml")    # read again: another object
    assert a is not b and a == b and hash(a) == hash(b)
    assert a.lower[2] == b.lower[2] and hash(a.lower[2]) == hash(b.lower[2])
    changed = a.replace(platform_mass_kg=a.platform_mass_kg + 1e-9)
    assert changed != a
    parts = list(a.upper)
    parts[4] = dataclasses.replace(parts[4], inertia_kg_m2=parts[4].inertia_kg_m2 * (1 + 1e-12))
    assert parts[4] != a.upper[4] and a.replace(upper=parts) != a
    assert a != sc.builtin_params("irregular")
    assert a.replace(name="other") != a                     # the name is a value too
    # the caches keyed by params share one entry for equal values
    assert sc.kernel.model(a, "full") is sc.kernel.model(b, "full")


def test_param_specs_toml_paths_point_at_the_flat_values(platform):
    """Each ParamSpec's TOML path, followed in the saved document, gives its flat value."""
    doc = sc.params.params_to_dict(platform)
    flat = sc.flatten_params(platform)
    for spec in sc.PARAM_SPECS:
        node = doc
        for key in spec.toml:
            node = node[key]
        assert node == flat[spec.name], spec.name
    assert sc.PARAM_SPECS[0].toml == ("legs", 0, "base_joint_m", 0)


def test_shipped_toml_files_are_laid_out_by_save_params():
    """The shipped files are exactly what save_params writes (compact vectors, one inertia row per line,
    header comment kept): regenerate with save_params(p, path, toml_comment(path)) after a change."""
    from stewart_core import params as P
    for name in sc.BUILTIN_PLATFORMS:
        path = Path(P.__file__).parent / "platforms" / f"{name}.toml"
        text = path.read_text()
        assert text == P.params_to_toml(sc.builtin_params(name), P.toml_comment(path)), name
        assert text.startswith("# ") and "com_m = [" in text and "\n    [" in text
        assert max(len(line) for line in text.splitlines() if not line.startswith("description")) < 100


def test_save_params_writes_the_readable_layout_and_round_trips(tmp_path, platform):
    path = tmp_path / "p.toml"
    sc.save_params(platform, path, comment="my platform\nsecond line")
    text = path.read_text()
    assert text.startswith("# my platform\n# second line\n\nname = ")
    assert "\ngravity_m_s2 = [" in text and text.count("[[legs]]") == 6 and "# leg 6" in text
    loaded = sc.load_params(path)
    assert loaded == platform
    assert sc.params.toml_comment(path) == "my platform\nsecond line"


def _runtime_imports(path: Path) -> set[str]:
    """Modules of stewart_core imported by ``path`` at run time (TYPE_CHECKING blocks excluded)."""
    import ast
    tree = ast.parse(path.read_text())
    out: set[str] = set()

    def visit(nodes):
        for node in nodes:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                if node.module:
                    out.add(node.module.split(".")[0])
                else:
                    out.update(a.name for a in node.names)
            for field in ("body", "orelse", "handlers", "finalbody"):
                visit(getattr(node, field, []) or [])
    visit(tree.body)
    return out


def test_stewart_core_import_graph_has_no_circle():
    pkg = Path(sc.__file__).parent
    graph = {p.stem: _runtime_imports(p) for p in pkg.glob("*.py") if p.stem not in ("__init__", "__main__")}
    assert graph["vocabulary"] == set(), "vocabulary must depend on nothing in the package"
    assert graph["geometry"] == set(), "geometry (the pose convention, eqs 1-4) must depend on nothing in the package"
    # the parameter model imports no physics: only the vocabulary and the pose geometry it validates
    # the home pose with (kinematics and dynamics build on params, not the other way round)
    assert graph["params"] == {"geometry", "vocabulary"}
    assert "params" in graph["kinematics"] and "kinematics" in graph["dynamics"]
    done: set[str] = set()

    def visit(node, stack):
        assert node not in stack, f"import circle: {' -> '.join(stack + [node])}"
        if node in done or node not in graph:
            return
        for dep in graph[node]:
            visit(dep, stack + [node])
        done.add(node)
    for node in graph:
        visit(node, [])


def test_a_parameter_set_is_flattened_once_and_handed_out_as_copies(monkeypatch):
    """One form across the stack: the flat values are made once per parameter set (the FMU, the
    logs, the tuning schedule and the hash all ask for them), and a caller's change stays its own."""
    from stewart_core import params as P

    p = sc.builtin_params("irregular").replace(platform_mass_kg=42.0)     # a fresh object
    walks = []
    real = P._flatten
    monkeypatch.setattr(P, "_flatten", lambda params: walks.append(1) or real(params))
    first = sc.flatten_params(p)
    first["platform.mass"] = -1.0
    second = sc.flatten_params(p)
    hash(p)
    assert second["platform.mass"] == 42.0 and second is not first
    assert len(walks) == 1


# --------------------------------------------------------------------------------------------
# one parameter = one row: the rules are data (params.CROSS_RULES, the rows of params.FIELDS),
# and both validations walk the list made of them (Python: params.CHECKS; C: the generated sk_checks)


def test_every_rule_across_rows_is_a_row_of_the_rule_table():
    from stewart_core import params, vocabulary

    used = {r.message for group in params.CROSS_RULES if group != params.ROWS for r in group}
    used |= {c.message for c in params.CHECKS if c.kind.startswith("inertia")}
    assert used == set(vocabulary.PARAM_RULES) - {"FINITE"}       # FINITE: the shape, before any check
    assert {c.kind for c in params.CHECKS} == set(params.RULE_KINDS)
    # every check names the value it checks, by its flat index: the C reads the same number
    first = {s.name.rsplit(".", 1)[0] if s.name.rsplit(".", 1)[-1] in ("x", "xx", "roll") else s.name: k
             for k, s in reversed(list(enumerate(sc.PARAM_SPECS)))}
    for c in params.CHECKS:
        assert c.index == first.get(c.field, first.get(c.field + ".x")), c
        assert c.against_index == tuple(first[a] for a in c.against), c


def _with_rule(monkeypatch, rule):
    """params.CHECKS as they are with ``rule`` added to the table (a new last group)."""
    from stewart_core import params
    from stewart_core.kernel import layout

    monkeypatch.setattr(params, "CROSS_RULES", (*params.CROSS_RULES, (rule,)))
    checks = params._checks()
    monkeypatch.setattr(params, "CHECKS", checks)
    monkeypatch.setattr(layout, "CHECKS", checks)
    return checks


def test_a_rule_added_to_the_table_is_checked_by_python_and_generated_for_the_kernel(monkeypatch):
    from stewart_core import params
    from stewart_core.kernel import layout

    p = sc.builtin_params("reference")
    assert not layout.is_stale()
    before = len(params.CHECKS)
    # a rule no platform should obey: every leg's lower centre of mass within the platform's mass [m]
    checks = _with_rule(monkeypatch, params.Rule("at_most", "lower.com_distance", "COM_IN_STROKE", ("platform.mass",)))
    assert len(checks) == before + 6 and checks[-6].field == "leg[1].lower.com_distance"
    with pytest.raises(sc.ParameterError) as info:
        p.replace(platform_mass_kg=0.001)
    assert str(info.value) == (f"invalid parameter leg[1].lower.com_distance = {p.lower[0].com_distance_m!r}: "
                               "beyond the maximum leg length 0.001")
    assert layout.is_stale()                                             # the header must be regenerated
    mass = [s.name for s in sc.PARAM_SPECS].index("platform.mass")
    assert f'"leg[6].lower.com_distance", {{{mass}, -1, -1, -1}}, "platform.mass", 5,' in layout.render()


def test_a_rule_whose_message_takes_other_arguments_than_its_kind_gives_is_refused(monkeypatch):
    from stewart_core import params
    from stewart_core.kernel import layout

    _with_rule(monkeypatch, params.Rule("at_most", "lower.com_distance", "UNIT_AXIS", ("stroke.max_length",)))
    with pytest.raises(RuntimeError, match=r"UNIT_AXIS.*takes %\('g',\), a at_most check gives %\('s',\)"):
        layout.render()


def test_the_c_kernel_checks_a_rule_added_to_the_table_without_a_line_of_c(monkeypatch, tmp_path):
    """sk_params.c compiled against the header generated from a changed table refuses what
    Python refuses, with the same message: the C holds only the kinds' computations."""
    import ctypes
    import shutil
    import subprocess

    from system_tools import require

    from stewart_core import kernel, params
    from stewart_core.kernel import layout

    cc = require("cc")
    _with_rule(monkeypatch, params.Rule("greater", "friction.prismatic", "STROKE_ORDER", ("platform.mass",)))
    for name in ("sk_params.c", "stewart_kernel.h", "sk_result_layout.h"):
        shutil.copy(kernel.KERNEL_DIR / name, tmp_path / name)
    (tmp_path / "sk_param_layout.h").write_text(layout.render())
    lib = tmp_path / "libskparams.so"
    out = subprocess.run([*cc, "-std=c99", "-shared", "-fPIC", "-O1", str(tmp_path / "sk_params.c"), "-o", str(lib),
                          "-lm"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    validate = ctypes.CDLL(str(lib)).sk_params_validate
    validate.argtypes = (ctypes.POINTER(ctypes.c_double), ctypes.c_char_p, ctypes.c_size_t)

    def c_verdict(flat: dict) -> tuple[int, str]:
        err = ctypes.create_string_buffer(1024)
        bad = validate((ctypes.c_double * len(sc.PARAM_SPECS))(*(flat[s.name] for s in sc.PARAM_SPECS)), err, 1024)
        return bad, err.value.decode()

    flat = sc.flatten_params(sc.builtin_params("reference"))
    assert c_verdict(flat) == (-1, "")
    flat["friction.prismatic"] = flat["platform.mass"] - 1.0
    with pytest.raises(sc.ParameterError) as info:
        sc.unflatten_params(flat)
    index = [s.name for s in sc.PARAM_SPECS].index("friction.prismatic")
    assert c_verdict(flat) == (index, str(info.value))
    assert str(info.value) == (f"invalid parameter friction.prismatic = {flat['friction.prismatic']!r}: "
                               f"must exceed stroke.min_length = {flat['platform.mass']!r}")


@pytest.mark.parametrize("platform", sc.BUILTIN_PLATFORMS)
def test_a_set_made_from_its_flat_form_keeps_it_bit_for_bit_and_never_walks_the_structure(monkeypatch, platform):
    """unflatten_params keeps the flat values it was given as the set's flat form (a tuned point of
    a run: the schedule, the FMU and the hash use them), and they are what the structure holds."""
    from stewart_core import params as P

    flat = sc.flatten_params(sc.builtin_params(platform))
    flat["leg[2].lower.inertia.xy"] = -0.0       # a sign the structure must keep too
    walks = []
    real = P._flatten
    monkeypatch.setattr(P, "_flatten", lambda params: walks.append(1) or real(params))
    p = sc.unflatten_params(flat)
    hash(p)
    got = sc.flatten_params(p)
    assert walks == []
    monkeypatch.undo()
    walked = P._flatten(p)                        # the structure read back, component by component
    assert list(got) == list(walked) == [s.name for s in sc.PARAM_SPECS]
    assert [v.hex() for v in got.values()] == [v.hex() for v in walked.values()] == \
        [float(flat[s.name]).hex() for s in sc.PARAM_SPECS]
    assert str(p.lower[1].inertia_kg_m2[0, 1]) == "-0.0" == str(p.lower[1].inertia_kg_m2[1, 0])
