"""The Parquet tables as others read them: SQL-friendly column names, every column's unit and
description in the file's schema, and where the numbers came from (provenance).

* :func:`sql_name`: a study's column names (``leg1.peak_force_N``, ``platform.mass``,
  ``leg[*].lower.mass``) as identifiers any SQL engine takes without quoting (``leg1_peak_force_N``,
  ``platform_mass``, ``leg_all_lower_mass``); the original name stays in the field's metadata;
* :func:`field_doc`: (unit, description) of a column of ``results.parquet`` or ``workspace.parquet``;
* :func:`provenance`: the project's revision, the package versions, the seed and the SHA-256 of every
  input file, stored under the file metadata key ``stewart_sweep`` (JSON).

The definitions of the metrics are :mod:`sweeps.metrics` (and docs/sweeps.md); this module only
describes them.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from pipelines.provenance import package_versions, project_revision

#: File metadata key of the provenance (JSON).
META_KEY = b"stewart_sweep"
#: Packages whose versions are recorded.
PACKAGES = ("stewart-fmu", "numpy", "scipy", "pyarrow", "dask", "distributed", "fmpy")

# per-leg columns: suffix -> (unit, description with {leg})
_LEG = {
    "peak_force_N": ("N", "max |actuator force| of leg {leg} over the steps with valid outputs"),
    "rms_force_N": ("N", "RMS actuator force of leg {leg} over the steps with valid outputs"),
    "max_push_N": ("N", "max extending (positive) actuator force of leg {leg}, valid steps"),
    "max_pull_N": ("N", "max retracting (negative) actuator force of leg {leg}, as a positive number, valid steps"),
    "force_speed": ("m/s, N", "leg {leg}'s force-speed front: the (|leg rate|, |force|) points of the valid steps "
                              "no other point exceeds in both, by rising speed (at most 16: a run of points "
                              "merged into its upper corner)"),
    "peak_power_W": ("W", "max |force x leg rate| of leg {leg} over the steps with valid outputs"),
    "peak_speed_m_s": ("m/s", "max |leg rate| of leg {leg} over the steps with valid outputs"),
    "min_length_m": ("m", "shortest length of leg {leg} over every commanded step"),
    "max_length_m": ("m", "longest length of leg {leg} over every commanded step"),
    "stroke_use": ("1", "(max - min length) / (stroke.max_length - stroke.min_length) of leg {leg}"),
    "required_force_N": ("N", "max |actuator force| of leg {leg} over the velocity and acceleration envelope"),
    "required_speed_m_s": ("m/s", "max |leg rate| of leg {leg} over the velocity envelope"),
    "required_power_W": ("W", "max over the velocity box's corners of the worst force times |leg rate|, leg {leg}"),
    "power_bound_W": ("W", "required force x required speed of leg {leg} (an upper bound of its peak power)"),
    "length_m": ("m", "length of leg {leg} at the pose"),
}
_CASE = {
    "case": ("", "position of the case in the design (0-based)"),
    "case_id": ("", "hash of the base and the case's factor values (the resume key)"),
    "ok": ("", "the case ran to the end"),
    "error": ("", "why the case did not run to the end ('' if it did)"),
    "violation": ("", "some commanded step violates a limit (stroke, singularity, conditioning, input)"),
    "violating_steps": ("1", "commanded steps that violate a limit"),
    "first_violation_s": ("s", "time of the first violating step (NaN: none)"),
    "stroke_margin_m": ("m", "min over legs and commanded steps of the distance to the nearer stroke end "
                             "(< 0: past the end)"),
    "singularity_margin_min": ("1", "min over legs and commanded steps of |n_i x u_i|"),
    "jacobian_cond_max": ("1", "max 1-norm condition number of the scaled Jacobian over the commanded steps"),
    "peak_force_max_N": ("N", "max over the legs of peak_force_N"),
    "rms_force_max_N": ("N", "max over the legs of rms_force_N"),
    "peak_power_max_W": ("W", "max over the legs of peak_power_W"),
    "peak_speed_max_m_s": ("m/s", "max over the legs of peak_speed_m_s"),
    "stroke_use_max": ("1", "max over the legs of stroke_use"),
    "status_flags": ("", "OR of the status flags over the steps (1 stroke, 2 near singular, 4 ill-conditioned, "
                         "8 invalid input, 16 non-finite)"),
    "steps": ("1", "commanded steps"),
    "valid_steps": ("1", "steps with outputs of their own pose"),
    "discarded_steps": ("1", "steps without valid outputs (discarded or held by the FMU)"),
    "sim_time_s": ("s", "simulated time"),
    "infeasible_pose_policy": ("", "the FMU's infeasible_pose_policy of the study"),
    "engine": ("", "kernel or fmu: the engine that gave the loads"),
    "wall_s": ("s", "wall time of the case on its worker"),
    "worker": ("", "host:pid of the process that ran the case"),
    "record_dir": ("", "the case's MCAP/rrd directory (with study.record)"),
    # workspace.parquet
    "x": ("m", "pose x"), "y": ("m", "pose y"), "z": ("m", "pose z"),
    "roll": ("rad", "pose roll"), "pitch": ("rad", "pose pitch"), "yaw": ("rad", "pose yaw"),
    "required_force_max_N": ("N", "max over the legs of required_force_N"),
    "required_speed_max_m_s": ("m/s", "max over the legs of required_speed_m_s"),
    "required_power_max_W": ("W", "max over the legs of required_power_W"),
    "power_bound_max_W": ("W", "max over the legs of power_bound_W"),
    "stroke_excursion": ("1", "max_i |l_i - l_mid| / half the stroke (> 1: outside)"),
    "singularity_margin": ("1", "min_i |n_i x u_i| at the pose"),
    "jacobian_cond": ("1", "1-norm condition number of the scaled Jacobian at the pose"),
    "status": ("", "OR of the kernel's flags over the pose's evaluations"),
    "feasible": ("", "no stroke, singularity, conditioning or non-finite flag at the pose"),
}


#: Column names that are SQL keywords, renamed in the tables.
RESERVED = {"case": "case_index"}


def sql_name(name: str) -> str:
    """``leg1.peak_force_N`` -> ``leg1_peak_force_N``, ``leg[*].lower.mass`` -> ``leg_all_lower_mass``,
    ``leg[2].upper.mass`` -> ``leg2_upper_mass``, ``case`` -> ``case_index`` (a keyword): letters,
    digits and ``_``, not starting with a digit."""
    if name in RESERVED:
        return RESERVED[name]
    out = name.replace("[*]", "_all").replace("[", "").replace("]", "")
    out = re.sub(r"[^A-Za-z0-9_]+", "_", out).strip("_")
    return out if out and not out[0].isdigit() else f"c_{out}"


def field_doc(name: str, factor_unit: str | None = None) -> tuple[str, str]:
    """(unit, description) of a column; ``factor_unit`` given: the column is that factor's."""
    if factor_unit is not None:
        return factor_unit, f"factor {name}: its value in this case"
    m = re.fullmatch(r"leg(\d)\.(.+)", name)
    if m and m.group(2) in _LEG:
        unit, text = _LEG[m.group(2)]
        return unit, text.format(leg=m.group(1))
    return _CASE.get(name, ("", ""))


def documented_schema(names: list[str], types: list[Any], factor_units: dict[str, str], provenance_json: str):
    """The schema of columns ``names`` of pyarrow ``types``: SQL names, each field's ``name``
    (original), ``unit`` and ``description`` in its metadata, the provenance in the file metadata."""
    import pyarrow as pa

    fields = []
    for name, typ in zip(names, types, strict=True):
        unit, text = field_doc(name, factor_units.get(name))
        fields.append(pa.field(sql_name(name), typ, metadata={b"name": name.encode(), b"unit": unit.encode(),
                                                              b"description": text.encode()}))
    return pa.schema(fields, metadata={META_KEY: provenance_json.encode()})


def with_docs(table, names: list[str], factor_units: dict[str, str], provenance_json: str):
    """``table`` (pyarrow, columns ``names`` in order) with the :func:`documented_schema`."""
    import pyarrow as pa

    schema = documented_schema(names, [f.type for f in table.schema], factor_units, provenance_json)
    return pa.Table.from_arrays(table.columns, schema=schema)


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def revision() -> str:
    """The project's git revision (``+dirty`` when the checkout has changes), or its version."""
    rev = project_revision()
    if rev["revision"] == "unknown":
        return f"stewart-fmu {package_versions(['stewart-fmu'])['stewart-fmu']}"
    return rev["revision"] + ("+dirty" if rev["dirty"] else "")


def provenance(what: str, inputs: dict[str, str | Path | None], extra: dict[str, Any]) -> str:
    """JSON: what the file is, the revision, package versions, ``extra`` (seed, design, ...) and the
    SHA-256 of every input file that exists (``inputs``: label -> path)."""
    hashes = {label: {"path": str(p), "sha256": file_sha256(p)} for label, p in inputs.items()
              if p is not None and Path(p).is_file()}
    return json.dumps({"table": what, "revision": revision(),
                       "packages": package_versions(PACKAGES), **extra, "inputs": hashes},
                      sort_keys=True, default=str)
