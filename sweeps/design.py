"""The sweep file: a base case, factors, a design -> the list of validated cases of a study.

A sweep file is TOML (format and every key: ``docs/sweeps.md``)::

    [study]
    name = "payload"                 # names the default output directory
    platform = "reference"           # built-in name or a platform TOML (relative to this file)
    design = "full_factorial"        # or "sampled" (then: samples = N)
    seed = 1                         # random factors and sampled designs are reproducible
    step_size = 0.002                # communication step h [s]
    duration = 1.0                   # [s]; default: the trajectory's natural duration
    variant = "full"                 # full | no_spin | massless_legs
    infeasible_pose_policy = "hold"  # discard | warning | hold (default: the FMU's, hold)
    f_ext = [0, 0, 0]                # [N], platform frame;  m_ext [N m] likewise

    [trajectory]                     # a pipelines.trajectories spec and its options
    type = "p2p"                     # p2p | sine | csv (csv: path = ...), or spec = "my.toml"
    move = 1.0

    [factors]
    "platform.mass" = [20.0, 40.0, 60.0]                       # a list of levels
    "friction.prismatic" = { from = 0.0, to = 200.0, num = 3 }  # evenly spaced, both ends included
    "trajectory.move" = { uniform = [0.5, 2.0], count = 4 }    # seeded random draws
    "variant" = ["full", "no_spin"]

Factor names: any flat platform parameter (:data:`stewart_core.PARAM_SPECS`, e.g.
``leg[1].lower.mass``; ``leg[*].…`` sets all six legs), ``trajectory.<option>`` (see
``stewart trajectories``), ``variant``, ``f_ext.x|y|z``, ``m_ext.x|y|z``.

Everything is checked here, before anything runs: every case's platform is rebuilt through
:func:`stewart_core.unflatten_params` (its validation) and its trajectory through
:func:`pipelines.trajectories.make_trajectory`.  Problems raise :class:`SweepError`, one line
naming the file, the field and the value.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import stewart_core as sc
from pipelines import tomlfile
from pipelines.errors import TrajectoryError, UserError
from pipelines.fmu_session import VARIANTS
from pipelines.runner import load_platform
from pipelines.trajectories import Trajectory, make_trajectory
from pipelines.tuning import DEFAULT_POLICY, POLICY_NAMES, policy_code

DESIGNS = ("full_factorial", "sampled")
#: Random distributions of a factor: name -> the two numbers it takes.
DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "normal": ("mean", "std")}
#: Cases of a design above which the file is refused (a typo like num = 1e6 should not start a study).
MAX_CASES = 100_000

_PARAM_NAMES = {s.name for s in sc.PARAM_SPECS}
_STUDY_KEYS = {"name", "platform", "design", "samples", "seed", "step_size", "duration", "variant", "f_ext",
               "m_ext", "estimate_derivatives", "record", "infeasible_pose_policy"}
_RECORD_SINKS = ("mcap", "rrd")


class SweepError(UserError):
    """A sweep file or a factor is invalid (one line naming the file, the field and the value)."""


@dataclass(frozen=True)
class Factor:
    """One factor: its name, kind (``param``, ``trajectory``, ``variant``, ``load``) and levels.

    For a random factor in a sampled design, ``levels`` is empty and ``draw`` gives the values.
    """

    name: str
    kind: str
    levels: tuple[Any, ...]
    distribution: tuple[str, float, float] | None = None

    @property
    def numeric(self) -> bool:
        return self.kind != "variant" and all(isinstance(v, int | float) and not isinstance(v, bool)
                                              for v in self.levels)


@dataclass(frozen=True)
class Case:
    """One co-simulation of a study: everything a worker needs, picklable, independent of files.

    index: position in the design (0-based); case_id: hash of the base and the factor values (stable
    across runs: the resume key); factors: {factor name: value}; params: flat platform parameters;
    trajectory: the built trajectory (carries its samples, so workers need no trajectory file);
    traj_spec/traj_options: how it was built (for the optional per-case recording).
    """

    index: int
    case_id: str
    factors: dict[str, Any]
    params: dict[str, float]
    trajectory: Trajectory
    traj_spec: str
    traj_options: dict[str, Any]
    variant: str
    step_size_s: float
    n_steps: int
    f_ext_N: tuple[float, float, float]
    m_ext_N_m: tuple[float, float, float]
    estimate_derivatives: bool
    record: tuple[str, ...] = ()
    policy: int = DEFAULT_POLICY          # the FMU's infeasible_pose_policy (code)


@dataclass
class Study:
    """A parsed sweep file: the base, the factors, and the expanded, validated cases."""

    path: Path
    name: str
    design: str
    seed: int
    platform: str
    factors: list[Factor]
    cases: list[Case]
    base: dict[str, Any] = field(default_factory=dict)   # JSON description of the base (study.json)

    @property
    def digest(self) -> str:
        """Hash of the base and the factor definitions: a results directory belongs to one study."""
        return _digest({"base": self.base, "factors": [(f.name, f.levels, f.distribution) for f in self.factors],
                        "design": self.design, "seed": self.seed, "n": len(self.cases)})


# --------------------------------------------------------------------------------------------
# reading


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """A sweep or workspace file's TOML document (:func:`pipelines.tomlfile.read_toml`: one-line
    :class:`SweepError` for a missing, unreadable, non-UTF-8 or malformed file)."""
    return tomlfile.read_toml(path, what, SweepError)


def load_study(path: str | Path) -> Study:
    """Parse, expand and validate a sweep file.  Raises :class:`SweepError`."""
    path = Path(path)
    doc = read_toml(path, "sweep")
    path = path.resolve()
    where = str(path)
    unknown = set(doc) - {"study", "trajectory", "factors", "workspace"}
    if unknown:
        raise SweepError(f"{where}: unknown table [{sorted(unknown)[0]}] (tables: study, trajectory, factors)")
    study = _table(doc, "study", where)
    bad = set(study) - _STUDY_KEYS
    if bad:
        raise SweepError(f"{where}: unknown key study.{sorted(bad)[0]} (keys: {', '.join(sorted(_STUDY_KEYS))})")
    name = str(study.get("name", re.sub(r"[^A-Za-z0-9_.-]+", "_", path.stem)))
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise SweepError(f"{where}: study.name = {name!r}: use letters, digits, '.', '_' or '-'")
    platform_spec = resolve_platform(study.get("platform", "reference"), path.parent, f"{where}: study.platform")
    design = study.get("design", "full_factorial")
    if design not in DESIGNS:
        raise SweepError(f"{where}: study.design = {design!r}: choose from {', '.join(DESIGNS)}")
    seed = _seed(study.get("seed", 0), f"{where}: study.seed")
    step = _positive(study.get("step_size", 1e-3), f"{where}: study.step_size")
    duration = study.get("duration")
    if duration is not None:
        duration = _positive(duration, f"{where}: study.duration")
    variant = _variant(study.get("variant", "full"), f"{where}: study.variant")
    try:
        policy = policy_code(study.get("infeasible_pose_policy", POLICY_NAMES[DEFAULT_POLICY]),
                             f"{where}: study.infeasible_pose_policy")
    except UserError as exc:
        raise SweepError(str(exc)) from None
    f_ext = _triple(study.get("f_ext", [0.0, 0.0, 0.0]), f"{where}: study.f_ext")
    m_ext = _triple(study.get("m_ext", [0.0, 0.0, 0.0]), f"{where}: study.m_ext")
    estimate = study.get("estimate_derivatives", False)
    if not isinstance(estimate, bool):
        raise SweepError(f"{where}: study.estimate_derivatives = {estimate!r}: expected true or false")
    record = study.get("record", [])
    if not isinstance(record, list) or any(r not in _RECORD_SINKS for r in record):
        raise SweepError(f"{where}: study.record = {record!r}: expected a list of {', '.join(_RECORD_SINKS)}")
    traj_spec, traj_options = trajectory_spec(doc.get("trajectory", {"type": "p2p"}), path.parent,
                                              f"{where}: [trajectory]")

    rng = np.random.default_rng(seed)
    if design == "sampled":
        samples = study.get("samples")
        if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_CASES:
            raise SweepError(f"{where}: study.samples = {samples!r}: a sampled design needs an integer number "
                             f"of cases in [1, {MAX_CASES}]")
    elif "samples" in study:
        raise SweepError(f"{where}: study.samples is only for design = \"sampled\" (this design is {design!r})")
    factors = [parse_factor(k, v, design, rng, f"{where}: factors") for k, v in _table(doc, "factors", where).items()]
    if not factors:
        raise SweepError(f"{where}: [factors] is empty: a study needs at least one factor")

    base_params = sc.flatten_params(_platform(platform_spec, where))
    if design == "full_factorial":
        n = math.prod(len(f.levels) for f in factors)
        if n > MAX_CASES:
            raise SweepError(f"{where}: the full factorial has {n} cases (more than {MAX_CASES}); "
                             "use fewer levels or design = \"sampled\"")
        combos = [dict(zip([f.name for f in factors], values, strict=True))
                  for values in itertools.product(*(f.levels for f in factors))]
    else:
        combos = [{} for _ in range(samples)]
        for f in factors:
            values = _draw(f, samples, rng)
            for combo, value in zip(combos, values, strict=True):
                combo[f.name] = value
    base = {"platform": platform_spec, "params": base_params, "trajectory": [traj_spec, _jsonable(traj_options)],
            "step_size_s": step, "duration_s": duration, "variant": variant, "f_ext_N": f_ext, "m_ext_N_m": m_ext,
            "estimate_derivatives": estimate, "infeasible_pose_policy": POLICY_NAMES[policy]}
    base_digest = _digest(base)
    kinds = {f.name: f.kind for f in factors}
    cases = [_make_case(i, combo, kinds, base, base_digest, traj_spec, traj_options, tuple(record), where)
             for i, combo in enumerate(combos)]
    return Study(path, name, design, seed, platform_spec, factors, cases, base)


def resolve_platform(spec: Any, base_dir: Path, where: str) -> str:
    """A built-in platform name, or a TOML path made absolute relative to the sweep file."""
    if not isinstance(spec, str) or not spec:
        raise SweepError(f"{where} = {spec!r}: expected a built-in name ({', '.join(sc.BUILTIN_PLATFORMS)}) "
                         "or a .toml file")
    if spec in sc.BUILTIN_PLATFORMS:
        return spec
    path = (base_dir / spec).resolve()
    if not path.is_file():
        raise SweepError(f"{where} = {spec!r}: no such platform file ({path}); built-in: "
                         f"{', '.join(sc.BUILTIN_PLATFORMS)}")
    return str(path)


def _platform(spec: str, where: str) -> sc.PlatformParams:
    try:
        return load_platform(spec)
    except (UserError, sc.ParameterError) as exc:
        raise SweepError(f"{where}: study.platform: {exc}") from None


def trajectory_spec(table: Any, base_dir: Path, where: str) -> tuple[str, dict[str, Any]]:
    """(spec, options) for :func:`make_trajectory` from the ``[trajectory]`` table.

    ``type = "p2p" | "sine" | "csv"`` with options, or ``spec = "PATH.toml" | "PATH.csv" | ...`` with
    options overriding the file's.  Paths are made absolute relative to the sweep file; nested
    tables become per-axis options (``[trajectory.amplitude] z = 0.04`` -> ``amplitude.z``).
    """
    if not isinstance(table, dict):
        raise SweepError(f"{where}: expected a table, got {table!r}")
    opts = dict(table)
    if ("type" in opts) == ("spec" in opts):
        raise SweepError(f"{where}: give exactly one of type = \"p2p\" | \"sine\" | \"csv\" or spec = \"FILE\"")
    spec = str(opts.pop("type", None) or opts.pop("spec"))
    if spec.startswith("csv:"):
        spec = f"csv:{(base_dir / spec[4:]).resolve()}"
    elif spec.lower().endswith((".toml", ".csv")):
        spec = str((base_dir / spec).resolve())
    flat: dict[str, Any] = {}
    for key, value in opts.items():
        if isinstance(value, dict):
            for sub, v in value.items():
                flat[f"{key}.{sub}"] = v
        else:
            flat[key] = value
    if "path" in flat:
        flat["path"] = str((base_dir / str(flat["path"])).resolve())
    return spec, flat


# --------------------------------------------------------------------------------------------
# factors


def factor_kind(name: str, where: str) -> str:
    """``param`` | ``trajectory`` | ``variant`` | ``load`` for a factor name, or a SweepError."""
    if name == "variant":
        return "variant"
    if name.startswith("trajectory."):
        if not name[len("trajectory."):]:
            raise SweepError(f"{where}: factor {name!r}: name a trajectory option, e.g. trajectory.move")
        return "trajectory"
    if re.fullmatch(r"[fm]_ext\.[xyz]", name):
        return "load"
    if name in _PARAM_NAMES or (name.startswith("leg[*].") and name.replace("leg[*].", "leg[1].", 1) in _PARAM_NAMES):
        return "param"
    close = difflib.get_close_matches(name, sorted(_PARAM_NAMES), n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    raise SweepError(f"{where}: unknown factor {name!r}: expected a flat platform parameter (e.g. platform.mass, "
                     f"leg[*].lower.mass), trajectory.<option>, variant, f_ext.x|y|z or m_ext.x|y|z{hint}")


def parse_factor(name: str, spec: Any, design: str, rng: np.random.Generator, where: str) -> Factor:
    """One ``[factors]`` entry: a list of levels, ``{from, to, num}``, ``{from, to, step}`` or a
    random distribution ``{uniform|loguniform = [a, b]}`` / ``{normal = [mean, std]}`` (with
    ``count = n`` levels in a full factorial; a sampled design draws one value per case)."""
    kind = factor_kind(name, where)
    label = f"{where}: {name}"
    if isinstance(spec, list):
        if not spec:
            raise SweepError(f"{label} = []: a factor needs at least one level")
        levels = tuple(_level(v, kind, label) for v in spec)
        return Factor(name, kind, levels)
    if not isinstance(spec, dict):
        raise SweepError(f"{label} = {spec!r}: expected a list of levels, {{from, to, num}}, {{from, to, step}} "
                         "or a distribution such as {uniform = [low, high]}")
    if kind == "variant":
        raise SweepError(f"{label} = {spec!r}: the variant factor takes a list of names ({', '.join(VARIANTS)})")
    keys = set(spec)
    dist = [d for d in DISTRIBUTIONS if d in keys]
    if dist:
        return _random_factor(name, kind, spec, dist, design, rng, label)
    if keys in ({"from", "to", "num"}, {"from", "to", "step"}):
        lo, hi = (_number(spec[k], f"{label}.{k}") for k in ("from", "to"))
        if "num" in keys:
            num = spec["num"]
            if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                raise SweepError(f"{label}.num = {num!r}: expected an integer >= 1")
            if num > 1 and lo == hi:
                raise SweepError(f"{label}: empty range from = to = {lo} with num = {num}")
            values = np.linspace(lo, hi, num)
        else:
            step = _number(spec["step"], f"{label}.step")
            if step == 0.0 or (hi - lo) * step < 0.0:
                raise SweepError(f"{label}: empty range from {lo} to {hi} with step {step}")
            count = int(math.floor((hi - lo) / step + 1e-9)) + 1
            if count > MAX_CASES:
                raise SweepError(f"{label}: {count} levels from {lo} to {hi} with step {step} (too many)")
            values = lo + step * np.arange(count)
        return Factor(name, kind, tuple(_level(float(v), kind, label) for v in values))
    raise SweepError(f"{label} = {spec!r}: expected {{from, to, num}}, {{from, to, step}} or a distribution "
                     f"({', '.join(DISTRIBUTIONS)}) with its two numbers")


def _random_factor(name, kind, spec, dist, design, rng, label) -> Factor:
    if len(dist) > 1:
        raise SweepError(f"{label}: give one distribution, got {', '.join(dist)}")
    d = dist[0]
    extra = set(spec) - {d, "count"}
    if extra:
        raise SweepError(f"{label}: unknown key {sorted(extra)[0]!r} (a random factor takes {d} = [a, b] and count)")
    pair = spec[d]
    if not isinstance(pair, list) or len(pair) != 2:
        raise SweepError(f"{label}.{d} = {pair!r}: expected [{', '.join(DISTRIBUTIONS[d])}]")
    a, b = (_number(x, f"{label}.{d}") for x in pair)
    if d in ("uniform", "loguniform") and not a < b:
        raise SweepError(f"{label}.{d} = {pair!r}: empty range, need low < high")
    if d == "loguniform" and a <= 0.0:
        raise SweepError(f"{label}.loguniform = {pair!r}: needs 0 < low < high")
    if d == "normal" and not b > 0.0:
        raise SweepError(f"{label}.normal = {pair!r}: std must be > 0")
    factor = Factor(name, kind, (), (d, a, b))
    if design == "sampled":
        if "count" in spec:
            raise SweepError(f"{label}.count: a sampled design draws study.samples values; drop count")
        return factor
    count = spec.get("count")
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise SweepError(f"{label}.count = {count!r}: a random factor in a full factorial needs count = "
                         "number of levels (an integer >= 1)")
    levels = tuple(_level(float(v), kind, label) for v in _sample(factor.distribution, count, rng))
    return Factor(name, kind, levels, factor.distribution)


def _sample(distribution: tuple[str, float, float], n: int, rng: np.random.Generator) -> np.ndarray:
    d, a, b = distribution
    if d == "uniform":
        return rng.uniform(a, b, n)
    if d == "loguniform":
        return np.exp(rng.uniform(math.log(a), math.log(b), n))
    return rng.normal(a, b, n)


def _draw(f: Factor, n: int, rng: np.random.Generator) -> list[Any]:
    """Sampled design: a random distribution is drawn from; a list of levels is sampled uniformly."""
    if f.distribution is not None and not f.levels:
        return [float(v) for v in _sample(f.distribution, n, rng)]
    idx = rng.integers(0, len(f.levels), n)
    return [f.levels[i] for i in idx]


def _level(value: Any, kind: str, label: str) -> Any:
    if kind == "variant":
        return _variant(value, label)
    if kind == "trajectory" and isinstance(value, str | list):
        return value                       # poses ("0,0,0.8,0,0,10deg" or lists), csv spline names, ...
    return _number(value, label)


# --------------------------------------------------------------------------------------------
# cases


def _make_case(index: int, combo: dict[str, Any], kinds: dict[str, str], base: dict[str, Any], base_digest: str,
               traj_spec: str, traj_options: dict[str, Any], record: tuple[str, ...], where: str) -> Case:
    label = f"{where}: case {index} ({_describe(combo)})"
    flat = dict(base["params"])
    options = dict(traj_options)
    variant = base["variant"]
    loads = {"f_ext": list(base["f_ext_N"]), "m_ext": list(base["m_ext_N_m"])}
    for name, value in combo.items():
        kind = kinds[name]
        if kind == "param":
            for i in range(1, 7) if name.startswith("leg[*].") else (None,):
                flat[name if i is None else name.replace("leg[*]", f"leg[{i}]", 1)] = float(value)
        elif kind == "trajectory":
            options[name[len("trajectory."):]] = value
        elif kind == "variant":
            variant = value
        else:
            group, axis = name.split(".")
            loads[group]["xyz".index(axis)] = float(value)
    try:
        params = sc.unflatten_params(flat, name=f"case{index}")
    except sc.ParameterError as exc:
        raise SweepError(f"{label}: {exc}") from None
    try:
        traj = make_trajectory(traj_spec, params.home_pose, options)
    except TrajectoryError as exc:
        # the message names the option; drop the prefix that points at `stewart run`'s command line
        text = re.sub(r"^--trajectory( / --traj-opt)?: ", "", str(exc))
        raise SweepError(f"{label}: [trajectory] {text}") from None
    if traj.set_requests:
        raise SweepError(f"{label}: [trajectory] {traj.set_requests[0].source}: parameter changes during a run "
                         "([[set]]) are for `stewart run`; a study varies parameters per case with [factors]")
    duration = traj.duration_s if base["duration_s"] is None else base["duration_s"]
    h = base["step_size_s"]
    n_steps = int(round(duration / h))
    if n_steps < 1:
        raise SweepError(f"{label}: the duration {duration} s is shorter than one step of {h} s")
    case_id = _digest({"base": base_digest, "factors": _jsonable(combo)})[:16]
    return Case(index, case_id, dict(combo), flat, traj, traj_spec, options, variant, h, n_steps,
                tuple(loads["f_ext"]), tuple(loads["m_ext"]), base["estimate_derivatives"], record,
                POLICY_NAMES.index(base["infeasible_pose_policy"]))


def _describe(combo: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in combo.items())


# --------------------------------------------------------------------------------------------
# small checks


def _table(doc: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    value = doc.get(key, {})
    if not isinstance(value, dict):
        raise SweepError(f"{where}: {key} must be a table [{key}], got {value!r}")
    return value


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SweepError(f"{where} = {value!r}: expected a number")
    x = float(value)
    if not math.isfinite(x):
        raise SweepError(f"{where} = {value!r}: must be finite")
    return x


def _positive(value: Any, where: str) -> float:
    x = _number(value, where)
    if not x > 0.0:
        raise SweepError(f"{where} = {value!r}: must be > 0")
    return x


def _seed(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise SweepError(f"{where} = {value!r}: expected an integer >= 0")
    return value


def _variant(value: Any, where: str) -> str:
    if value not in VARIANTS:
        raise SweepError(f"{where}: unknown variant {value!r} (choose from {', '.join(VARIANTS)})")
    return str(value)


def _triple(value: Any, where: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise SweepError(f"{where} = {value!r}: expected 3 numbers [x, y, z]")
    return tuple(_number(v, where) for v in value)  # type: ignore[return-value]


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple | np.ndarray):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(_jsonable(obj), sort_keys=True, default=str).encode()).hexdigest()
