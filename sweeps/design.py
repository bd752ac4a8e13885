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

import hashlib
import itertools
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

import stewart_core as sc
from pipelines import tomlfile
from pipelines.errors import TrajectoryError, UserError
from pipelines.run_inputs import MAX_STEPS, load_platform
from pipelines.trajectories import Trajectory, make_trajectory
from pipelines.trajectories import _load_toml as read_trajectory_file
from pipelines.tuning import DEFAULT_POLICY, POLICY_NAMES, policy_code
from pipelines.tuning import VARIANT_NAMES as VARIANTS
from stewart_core import kernel as sc_kernel

#: full_factorial: every combination of levels; sampled: independent random draws; latin_hypercube and
#: sobol: scipy.stats.qmc designs over the factors' unit cube (a factor with levels takes the level of
#: its stratum, a distribution its inverse CDF).
DESIGNS = ("full_factorial", "sampled", "latin_hypercube", "sobol", "saltelli")
#: Designs drawn from ``samples`` (the others from the factors' levels).  ``saltelli``: SALib's sample
#: for Sobol' indices, samples x (factors + 2) cases.
SAMPLED_DESIGNS = ("sampled", "latin_hypercube", "sobol", "saltelli")
#: Random distributions of a factor: name -> the two numbers it takes.
DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "normal": ("mean", "std")}
#: Cases of a design above which the file is refused (a typo like num = 1e6 should not start a study).
MAX_CASES = 100_000
#: Commanded steps a study may plan, cases x the longest case (each case at most a run's MAX_STEPS):
#: about a day of one core's kernel work, far more on the FMU.
MAX_STUDY_STEPS = 10_000_000_000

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
class CaseBase:
    """What every case of a study shares: the base platform, trajectory, step and loads.

    One object per study, referenced by its cases, so a Dask task of many cases pickles it once.
    The trajectory is held as its kind and options (a TOML trajectory file is read once, on the
    client); a CSV trajectory travels built, with its samples (``csv``), so workers need no files.
    """

    digest: str                       # hash of the base (part of every case id)
    where: str                        # the sweep file, for error messages
    params: dict[str, float]          # flat base platform parameters
    kinds: dict[str, str]             # factor name -> param | trajectory | variant | load
    traj_kind: str                    # p2p | sine | csv
    traj_options: dict[str, Any]      # the trajectory's options (file and [trajectory] table)
    csv: dict[str, Trajectory]        # built CSV trajectories by their options' key
    variant: str
    step_size_s: float
    duration_s: float | None          # None: the trajectory's natural duration
    f_ext_N: tuple[float, float, float]
    m_ext_N_m: tuple[float, float, float]
    estimate_derivatives: bool
    record: tuple[str, ...] = ()
    policy: int = DEFAULT_POLICY      # the FMU's infeasible_pose_policy (code)


#: Built platforms and trajectories of this process, by (base digest, the factor values they depend
#: on): cases that share a parameter set share one validated PlatformParams (bounded: a sampled
#: design has as many sets as cases).
_BUILT: dict[tuple, Any] = {}
_MAX_BUILT = 512


def _memo(key: tuple, build):
    value = _BUILT.get(key)
    if value is None:
        if len(_BUILT) >= _MAX_BUILT:
            _BUILT.pop(next(iter(_BUILT)))
        value = _BUILT[key] = build()
    return value


@dataclass(frozen=True)
class Geometry:
    """What the limit checks need of a platform: U-joint centres b_i and unit axes u_i (6, 3) in {W}
    [m, 1], and the stroke [m]."""

    base_joints_m: np.ndarray
    base_axes: np.ndarray
    stroke_min_m: float
    stroke_max_m: float


@dataclass(frozen=True)
class Case:
    """One case of a study: its position, id and factor values on the shared :class:`CaseBase`.

    index: position in the design (0-based); case_id: hash of the base and the factor values (stable
    across runs: the resume key); factors: {factor name: value}.  The platform and the trajectory are
    built (and validated) on first use, wherever the case is: :meth:`platform` raises
    :class:`SweepError` naming the case, the field and the value.
    """

    index: int
    case_id: str
    factors: dict[str, Any]
    base: CaseBase

    def __getstate__(self):                     # ship the fields, not what was built from them
        return {k: self.__dict__[k] for k in ("index", "case_id", "factors", "base")}

    def __setstate__(self, state):
        self.__dict__.update(state)

    @property
    def label(self) -> str:
        return f"{self.base.where}: case {self.index} ({_describe(self.factors)})"

    def _of(self, kind: str) -> tuple:
        """This case's factors of ``kind`` as a memo key: hashable also for list levels (a pose)."""
        return tuple((k, json.dumps(_jsonable(v), sort_keys=True)) for k, v in self.factors.items()
                     if self.base.kinds.get(k) == kind)

    @cached_property
    def params(self) -> dict[str, float]:
        """Flat platform parameters: the base with this case's parameter factors."""
        flat = dict(self.base.params)
        for name, value in self.factors.items():
            if self.base.kinds.get(name) == "param":
                for i in range(1, 7) if name.startswith("leg[*].") else (None,):
                    flat[name if i is None else name.replace("leg[*]", f"leg[{i}]", 1)] = float(value)
        return flat

    @cached_property
    def param_values(self) -> tuple[float, ...]:
        """The flat parameters in :data:`stewart_core.PARAM_SPECS` order (the kernel's and the FMU's)."""
        flat = self.params
        return tuple(flat[s.name] for s in sc.PARAM_SPECS)

    def check_params(self) -> None:
        """The kernel's validation of the parameters (sk_params.c, the same rules as
        :func:`stewart_core.unflatten_params` and the FMU's): microseconds, so every case is checked."""
        index, message = sc_kernel.validate(self.param_values)
        if index >= 0:
            raise SweepError(f"{self.label}: {message}")

    @cached_property
    def platform(self) -> sc.PlatformParams:
        """The case's platform as a :class:`stewart_core.PlatformParams` (validated)."""
        def build():
            try:
                return sc.unflatten_params(self.params, name=f"case{self.index}")
            except sc.ParameterError as exc:
                raise SweepError(f"{self.label}: {exc}") from None

        return _memo((self.base.digest, "platform", self._of("param")), build)

    @cached_property
    def model(self) -> Any:
        """The kernel's model of the case's parameters and variant, built once per process for each
        distinct set (what :func:`stewart_core.inverse_dynamics_batch` evaluates, without the
        PlatformParams round trip)."""
        def build():
            self.check_params()
            return sc_kernel.load().Model(self.param_values, sc_kernel.VARIANT_CODES[sc.Variant(self.variant)])

        return _memo((self.base.digest, "model", self._of("param"), self.variant), build)

    @cached_property
    def geometry(self) -> Geometry:
        flat = self.params

        def vectors(what: str) -> np.ndarray:
            return np.array([[flat[f"leg[{i}].{what}.{a}"] for a in "xyz"] for i in range(1, 7)])

        return Geometry(vectors("base_joint"), vectors("base_axis"), flat["stroke.min_length"],
                        flat["stroke.max_length"])

    @property
    def traj_spec(self) -> str:
        return self.base.traj_kind

    @cached_property
    def traj_options(self) -> dict[str, Any]:
        options = dict(self.base.traj_options)
        for name, value in self.factors.items():
            if self.base.kinds.get(name) == "trajectory":
                options[name[len("trajectory."):]] = value
        return options

    @cached_property
    def trajectory(self) -> Trajectory:
        """The built trajectory (poses default to the case's home pose)."""
        home = np.array([self.params[f"home.{axis}"] for axis in sc.vocabulary.POSE_AXES])
        key = (self.base.digest, "trajectory", self._of("trajectory"), tuple(home.tolist()))

        def build():
            if self.base.traj_kind == "csv":
                built = self.base.csv.get(_options_key(self.traj_options))
                if built is not None:
                    return built
            try:
                return make_trajectory(self.base.traj_kind, home, self.traj_options)
            except TrajectoryError as exc:
                # the message names the option; drop the prefix that points at `stewart run`'s command line
                text = re.sub(r"^--trajectory( / --traj-opt)?: ", "", str(exc))
                raise SweepError(f"{self.label}: [trajectory] {text}") from None

        return _memo(key, build)

    @property
    def variant(self) -> str:
        return str(self.factors.get("variant", self.base.variant))

    def _load(self, group: str) -> tuple[float, float, float]:
        out = list(self.base.f_ext_N if group == "f_ext" else self.base.m_ext_N_m)
        for axis in range(3):
            name = f"{group}.{'xyz'[axis]}"
            if name in self.factors:
                out[axis] = float(self.factors[name])
        return tuple(out)  # type: ignore[return-value]

    @property
    def f_ext_N(self) -> tuple[float, float, float]:
        return self._load("f_ext")

    @property
    def m_ext_N_m(self) -> tuple[float, float, float]:
        return self._load("m_ext")

    @property
    def step_size_s(self) -> float:
        return self.base.step_size_s

    @cached_property
    def n_steps(self) -> int:
        """This case's commanded steps (:func:`case_steps`: at most a run's)."""
        if self.base.duration_s is not None:
            return case_steps(self.base.duration_s, self.base.step_size_s, self.label, "study.duration")
        return case_steps(self.trajectory.duration_s, self.base.step_size_s, self.label, "the trajectory's duration")

    @property
    def estimate_derivatives(self) -> bool:
        return self.base.estimate_derivatives

    @property
    def record(self) -> tuple[str, ...]:
        return self.base.record

    @property
    def policy(self) -> int:
        return self.base.policy

    def check(self) -> None:
        """Check the parameters, build the trajectory (raises :class:`SweepError`)."""
        self.check_params()
        _ = self.trajectory, self.n_steps


class CaseTable(Sequence):
    """The cases of a study, made on access from the factor values (a case is a few hundred bytes
    until it is used; 100 000 cases fit in tens of MB)."""

    def __init__(self, names: list[str], values: list[tuple], ids: list[str], base: CaseBase):
        self.names, self.values, self.ids, self.base = names, values, ids, base

    def __len__(self) -> int:
        return len(self.values)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(i)
        return Case(i, self.ids[i], dict(zip(self.names, self.values[i], strict=True)), self.base)


@dataclass
class Study:
    """A parsed sweep file: the base, the factors, and the expanded, validated cases."""

    path: Path
    name: str
    design: str
    seed: int
    platform: str
    factors: list[Factor]
    cases: Sequence[Case]
    base: dict[str, Any] = field(default_factory=dict)   # JSON description of the base (study.json)

    @property
    def digest(self) -> str:
        """Hash of what a results directory belongs to: the base, the design and its seed, the factor
        names -- not the levels or the number of samples, so a study extended with more levels or
        samples reuses the cases that ran (a case id is its base and factor values)."""
        return _digest({"base": self.base, "factors": [f.name for f in self.factors], "design": self.design,
                        "seed": self.seed})


# --------------------------------------------------------------------------------------------
# reading


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """A sweep or workspace file's TOML document (:func:`pipelines.tomlfile.read_toml`: one-line
    :class:`SweepError` for a missing, unreadable, non-UTF-8 or malformed file)."""
    return tomlfile.read_toml(path, what, SweepError)


def load_study(path: str | Path, progress: bool = False) -> Study:
    """Parse, expand and validate a sweep file.  Raises :class:`SweepError`.

    Every factor and every case's parameters are checked here (the kernel's validation, microseconds
    a case); so is every distinct trajectory up to :data:`VALIDATED_TRAJECTORIES` (then those holding
    each numeric trajectory factor's extremes and the first ones).  A case whose trajectory was not
    built here is built on its worker, and an invalid one is recorded as failed with the same
    one-line message.  ``progress``: a progress bar on stderr.
    """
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
    name = study.get("name", re.sub(r"[^A-Za-z0-9_.-]+", "_", path.stem))
    if not isinstance(name, str):
        raise SweepError(f"{where}: study.name = {name!r}: expected a text (a TOML string)")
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

    if design in SAMPLED_DESIGNS:
        samples = study.get("samples")
        if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_CASES:
            raise SweepError(f"{where}: study.samples = {samples!r}: a {design} design needs an integer number "
                             f"of cases in [1, {MAX_CASES}]")
    elif "samples" in study:
        raise SweepError(f"{where}: study.samples is only for designs {', '.join(SAMPLED_DESIGNS)} (this design is "
                         f"{design!r})")
    factors = [parse_factor(k, v, design, seed, f"{where}: factors")
               for k, v in _table(doc, "factors", where).items()]
    if not factors:
        raise SweepError(f"{where}: [factors] is empty: a study needs at least one factor")

    base_params = sc.flatten_params(_platform(platform_spec, where))
    names = [f.name for f in factors]
    if duration is not None:     # the plan's size before anything is drawn (else: once the trajectories are built)
        n = math.prod(len(f.levels) for f in factors) if design == "full_factorial" else \
            samples * (len(factors) + 2) if design == "saltelli" else samples
        check_plan(n, case_steps(duration, step, where, "study.duration"), where)
    if design == "full_factorial":
        n = math.prod(len(f.levels) for f in factors)
        if n > MAX_CASES:
            raise SweepError(f"{where}: the full factorial has {n} cases (more than {MAX_CASES}); "
                             "use fewer levels or design = \"sampled\"")
        values = list(itertools.product(*(f.levels for f in factors)))
    elif design == "sampled":
        values = list(zip(*(_draw(f, samples, factor_rng(seed, f.name)) for f in factors), strict=True))
    else:
        if design == "saltelli" and samples * (len(factors) + 2) > MAX_CASES:
            raise SweepError(f"{where}: study.samples = {samples}: a saltelli design has samples x (factors + 2) = "
                             f"{samples * (len(factors) + 2)} cases (more than {MAX_CASES})")
        values = list(zip(*_qmc_values(design, factors, samples, seed), strict=True))
    base = {"platform": platform_spec, "params": base_params, "trajectory": [traj_spec, _jsonable(traj_options)],
            "step_size_s": step, "duration_s": duration, "variant": variant, "f_ext_N": f_ext, "m_ext_N_m": m_ext,
            "estimate_derivatives": estimate, "infeasible_pose_policy": POLICY_NAMES[policy]}
    base_digest = _digest(base)
    kind, options, csv = _resolve_trajectory(traj_spec, traj_options, factors, base_params, where)
    kinds = {f.name: f.kind for f in factors}
    case_base = CaseBase(base_digest, where, base_params, kinds, kind, options, csv, variant, step, duration,
                         f_ext, m_ext, estimate, tuple(record), policy)
    bar = _bar(progress, len(values) * 2, "planning")
    ids = []
    dumps, sha256 = json.JSONEncoder(sort_keys=True, default=str).encode, hashlib.sha256
    for i, v in enumerate(values):
        # = _digest({"base": ..., "factors": ...})[:16]; the values are plain already (floats, strings, lists)
        ids.append(sha256(dumps({"base": base_digest, "factors": dict(zip(names, v, strict=True))})
                          .encode()).hexdigest()[:16])
        if bar is not None and i % 1000 == 999:
            bar.update(1000)
    if bar is not None:
        bar.update(len(values) % 1000)
    cases = CaseTable(names, values, ids, case_base)
    _validate(cases, factors, bar)
    if bar is not None:
        bar.close()
    return Study(path, name, design, seed, platform_spec, factors, cases, base)


#: Distinct trajectories checked before a study runs (building one costs tens of microseconds).
VALIDATED_TRAJECTORIES = 2000


def _validate(cases: CaseTable, factors: list[Factor], bar) -> None:
    """Build the cases' distinct platforms and trajectories (the first problem raises SweepError)."""
    param_cols = [j for j, f in enumerate(factors) if f.kind == "param"]
    # a trajectory depends on its options and on the home pose (pose options default to it)
    traj_cols = [j for j, f in enumerate(factors) if f.kind == "trajectory" or f.name.startswith("home.")]
    by_params: dict[tuple, int] = {}
    by_traj: dict[tuple, int] = {}
    for i, v in enumerate(cases.values):
        by_params.setdefault(tuple(v[j] for j in param_cols), i)
        by_traj.setdefault(tuple(str(v[j]) for j in traj_cols), i)
    for i in by_params.values():
        cases[i].check_params()
    traj_cases = list(by_traj.values())
    if len(traj_cases) > VALIDATED_TRAJECTORIES:
        # each numeric factor's smallest and largest value, then the first in case order
        chosen: dict[int, None] = {}
        for j in traj_cols:
            if factors[j].distribution is not None or factors[j].numeric:
                column = np.array([v[j] for v in cases.values], dtype=float)
                chosen.update({int(np.argmin(column)): None, int(np.argmax(column)): None})
        for i in traj_cases:
            if len(chosen) >= VALIDATED_TRAJECTORIES:
                break
            chosen.setdefault(i, None)
        traj_cases = list(chosen)
    longest = max(cases[i].n_steps for i in traj_cases)   # (builds each trajectory: the first problem raises)
    check_plan(len(cases), longest, cases.base.where)
    if bar is not None:
        bar.update(len(cases))


def case_steps(duration: float, step: float, where: str, source: str) -> int:
    """round(duration / step): at least 1, at most the runner's MAX_STEPS (a huge or overflowing
    duration, a tiny step: one line naming both, never an OverflowError)."""
    ratio = duration / step
    if not ratio <= MAX_STEPS:               # also catches inf and nan
        raise SweepError(f"{where}: {source} = {duration:g} s at study.step_size = {step:g} s would be {ratio:.3g} "
                         f"steps; a case has at most {MAX_STEPS:,} steps (as a run)")
    n = int(round(ratio))
    if n < 1:
        raise SweepError(f"{where}: the duration {duration} s is shorter than one step of {step} s")
    return n


def check_plan(n_cases: int, steps: int, where: str) -> None:
    """At most :data:`MAX_STUDY_STEPS` commanded steps in the study (``steps``: its longest case)."""
    if n_cases * steps > MAX_STUDY_STEPS:
        raise SweepError(f"{where}: {n_cases} cases of up to {steps} steps = {n_cases * steps:.3g} steps; a study "
                         f"plans at most {MAX_STUDY_STEPS:,} commanded steps (fewer cases, a larger step_size or a "
                         "shorter duration)")


def _bar(enabled: bool, total: int, desc: str):
    if not enabled:
        return None
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", file=sys.stderr, mininterval=0.3, leave=False)


def _options_key(options: dict[str, Any]) -> str:
    return json.dumps(_jsonable(options), sort_keys=True, default=str)


def _resolve_trajectory(spec: str, options: dict[str, Any], factors: list[Factor], params: dict[str, float],
                        where: str) -> tuple[str, dict[str, Any], dict[str, Trajectory]]:
    """(kind, options, built CSV trajectories) of the ``[trajectory]`` table: a TOML trajectory file is
    read here once (its options, overridden by the table's); a CSV trajectory is built here for each
    distinct set of its options, so its samples travel with the cases and workers need no file."""
    kind, merged = spec, dict(options)
    try:
        if spec.lower().endswith(".toml"):
            kind, raw, _, requests = read_trajectory_file(Path(spec))
            if requests:
                raise SweepError(f"{where}: [trajectory] {spec}: parameter changes during a run ([[set]]) are "
                                 "for `stewart run`; a study varies parameters per case with [factors]")
            if kind == "csv" and "path" in raw:
                raw["path"] = str(Path(spec).parent / raw["path"])
            merged = {**raw, **options}
        elif spec.startswith("csv:") or spec.lower().endswith(".csv"):
            kind, merged = "csv", {"path": spec[4:] if spec.startswith("csv:") else spec, **options}
    except TrajectoryError as exc:
        raise SweepError(f"{where}: [trajectory] {exc}") from None
    csv: dict[str, Trajectory] = {}
    if kind == "csv":
        home = sc.unflatten_params(params).home_pose
        combos = itertools.product(*(f.levels or (None,) for f in factors if f.kind == "trajectory"))
        tnames = [f.name[len("trajectory."):] for f in factors if f.kind == "trajectory"]
        for combo in combos:
            opts = {**merged, **{k: v for k, v in zip(tnames, combo, strict=True) if v is not None}}
            try:
                csv[_options_key(opts)] = make_trajectory("csv", home, opts)
            except TrajectoryError as exc:
                text = re.sub(r"^--trajectory( / --traj-opt)?: ", "", str(exc))
                raise SweepError(f"{where}: [trajectory] {text}") from None
    return kind, merged, csv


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
    import difflib  # only for the message of a name that is not known

    close = difflib.get_close_matches(name, sorted(_PARAM_NAMES), n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    raise SweepError(f"{where}: unknown factor {name!r}: expected a flat platform parameter (e.g. platform.mass, "
                     f"leg[*].lower.mass), trajectory.<option>, variant, f_ext.x|y|z or m_ext.x|y|z{hint}")


def parse_factor(name: str, spec: Any, design: str, seed: int, where: str) -> Factor:
    """One ``[factors]`` entry: a list of levels, ``{from, to, num}``, ``{from, to, step}`` or a
    random distribution ``{uniform|loguniform = [a, b]}`` / ``{normal = [mean, std]}`` (with
    ``count = n`` levels in a full factorial, drawn from :func:`factor_rng` of ``seed``; a sampled
    design draws one value per case)."""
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
        return _random_factor(name, kind, spec, dist, design, seed, label)
    if keys in ({"from", "to", "num"}, {"from", "to", "step"}):
        lo, hi = (_number(spec[k], f"{label}.{k}") for k in ("from", "to"))
        if "num" in keys:
            num = spec["num"]
            if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                raise SweepError(f"{label}.num = {num!r}: expected an integer >= 1")
            _check_level_count(num, f"{label}.num")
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


def _check_level_count(n: int, label: str) -> None:
    """A factor has at most :data:`MAX_CASES` levels (checked before any is made or drawn)."""
    if n > MAX_CASES:
        raise SweepError(f"{label} = {n}: more levels than a study may have ({MAX_CASES})")


def _random_factor(name, kind, spec, dist, design, seed, label) -> Factor:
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
    if design in SAMPLED_DESIGNS:
        if "count" in spec:
            raise SweepError(f"{label}.count: a {design} design draws study.samples values; drop count")
        return factor
    count = spec.get("count")
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise SweepError(f"{label}.count = {count!r}: a random factor in a full factorial needs count = "
                         "number of levels (an integer >= 1)")
    _check_level_count(count, f"{label}.count")
    levels = tuple(_level(float(v), kind, label) for v in _sample(factor.distribution, count, factor_rng(seed, name)))
    return Factor(name, kind, levels, factor.distribution)


def factor_rng(seed: int, name: str) -> np.random.Generator:
    """Each factor's own random stream (seeded by the study's seed and the factor's name): a study with
    more samples, or another factor, draws the first values of every factor as before -- extending a
    study keeps the cases that ran."""
    return np.random.default_rng([seed, int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")])


def _qmc_values(design: str, factors: list[Factor], n: int, seed: int) -> list[list[Any]]:
    """Per factor, n values of a Latin hypercube or a scrambled Sobol' sequence (scipy.stats.qmc) over
    the factors' unit cube: a distribution maps its coordinate through its inverse CDF, a factor with
    levels takes level floor(u k) of its k.  A Sobol' sequence is a sequence: the first n points of a
    larger study are these, so it extends without redrawing (a Latin hypercube is redrawn)."""
    import warnings

    from scipy.stats import norm, qmc

    d = len(factors)
    if design == "latin_hypercube":
        u = qmc.LatinHypercube(d=d, seed=seed).random(n)
    elif design == "saltelli":
        try:
            from SALib.sample import sobol as saltelli
        except ImportError:
            raise SweepError("study.design = \"saltelli\" needs SALib: pip install 'stewart-fmu[sweep]'") from None

        problem = {"num_vars": d, "names": [f.name for f in factors], "bounds": [[0.0, 1.0]] * d}
        with warnings.catch_warnings():          # n not a power of 2: SALib warns, the estimate is still valid
            warnings.simplefilter("ignore", UserWarning)
            u = saltelli.sample(problem, n, calc_second_order=False, seed=seed)
        u = np.clip(u, 0.0, np.nextafter(1.0, 0.0))
    else:
        with warnings.catch_warnings():          # n not a power of 2: fine, only the balance is not perfect
            warnings.simplefilter("ignore", UserWarning)
            u = qmc.Sobol(d=d, scramble=True, seed=seed).random(n)
    out: list[list[Any]] = []
    for j, f in enumerate(factors):
        col = u[:, j]
        if f.distribution is not None and not f.levels:
            dist, a, b = f.distribution
            if dist == "uniform":
                values = a + col * (b - a)
            elif dist == "loguniform":
                values = np.exp(math.log(a) + col * (math.log(b) - math.log(a)))
            else:
                values = norm.ppf(np.clip(col, 1e-12, 1 - 1e-12), loc=a, scale=b)
            out.append([float(v) for v in values])
        else:
            idx = np.minimum((col * len(f.levels)).astype(int), len(f.levels) - 1)
            out.append([f.levels[i] for i in idx])
    return out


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
