"""Parameter model: validation names the bad field and value; TOML and flat forms round-trip."""

from __future__ import annotations

import dataclasses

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
