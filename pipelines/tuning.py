"""Changes of the FMU's tunable parameters during a run, and the infeasible-pose policy by name.

A run can change a tunable parameter (``variability="tunable"`` in the interface table: the
payload, the legs' mass properties, friction, gravity, stroke, ``variant``,
``infeasible_pose_policy``) at a time of its choice: ``stewart run --set TIME:NAME=VALUE`` or a
``[[set]]`` table of a TOML trajectory (:class:`SetRequest`).  :func:`plan_changes` turns the
requests into a :class:`Schedule` before the run starts, and checks every one of them the way the
FMU will (so a run never fails halfway on a value that could be checked first):

* NAME is a tunable parameter of the interface table (a fixed or unknown name is refused);
* VALUE is a finite number (a Real), or a name or code of ``variant`` / ``infeasible_pose_policy``;
* TIME lies in the run: 0 <= TIME <= the last communication point (N-1) h;
* the parameter set after each communication point's changes passes stewart_core's validation
  (:func:`stewart_core.unflatten_params`: positive masses, a valid inertia, the home pose inside
  the stroke, ...), the same rules the FMU's ``model_tune`` applies.

A change is applied at the first communication point t_k = k h >= TIME (a TIME within 1e-9 h of a
point counts as that point), before that step: the runner sets it between ``fmi2DoStep(t_{k-1})``
and ``fmi2DoStep(t_k)``, all Real changes of a point in one ``fmi2SetReal`` call and the Integer
ones in one ``fmi2SetInteger`` call (the FMU validates each call as a whole).  Every change is a
:class:`ParamChange`: it is logged as an event in both files, listed in the run's metadata (what
``stewart replay`` applies again) and in summary.json.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import stewart_core as sc
from fmu import stewart_platform_interface as interface

from .errors import UserError

#: The policy names in code order (the FMU's Integer ``infeasible_pose_policy`` is the code).
POLICY_NAMES: tuple[str, ...] = tuple(name for name, _ in interface.POLICIES)
#: The variant names in code order (the FMU's Integer ``variant`` is the code).
VARIANT_NAMES: tuple[str, ...] = tuple(v.name for v in sc.vocabulary.VARIANTS)
#: The FMU's default infeasible_pose_policy (code), as the interface table states it.
DEFAULT_POLICY: int = interface.DEFAULT_POLICY

_VARIABLES = {v.name: v for v in interface.variables() if v.causality == "parameter"}
#: The tunable parameters, by name (a Real platform parameter, ``variant`` or ``infeasible_pose_policy``).
TUNABLE: dict[str, interface.Variable] = {n: v for n, v in _VARIABLES.items() if v.variability == "tunable"}
#: Names of the Integer parameters whose values have names, and those names in code order.
ENUMS: dict[str, tuple[str, ...]] = {"variant": VARIANT_NAMES, "infeasible_pose_policy": POLICY_NAMES}
#: A TIME this close to a communication point (relative to the step) counts as that point.
TIME_TOLERANCE = 1e-9


class ParameterChangeError(UserError):
    """A requested parameter change is invalid (one line naming where it was given and why)."""


def policy_code(value: Any, where: str) -> int:
    """The code of an infeasible-pose policy given by name (``hold``) or code (2, ``"2"``)."""
    return _enum_code("infeasible_pose_policy", value, where)


def policy_name(code: int) -> str:
    return POLICY_NAMES[int(code)]


def _enum_code(name: str, value: Any, where: str) -> int:
    names = ENUMS[name]
    if isinstance(value, str) and value.strip() in names:
        return names.index(value.strip())
    code: int | None = None
    if isinstance(value, int) and not isinstance(value, bool):
        code = value
    elif isinstance(value, str) and value.strip().lstrip("+-").isdigit():
        code = int(value.strip())
    if code is not None and 0 <= code < len(names):
        return code
    choices = ", ".join(f"{n} ({i})" for i, n in enumerate(names))
    raise ParameterChangeError(f"{where}: {value!r} is no {name}: choose from {choices}")


def _real(value: Any, where: str, name: str) -> float:
    if isinstance(value, bool):
        raise ParameterChangeError(f"{where}: {name} takes a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterChangeError(f"{where}: {name} takes a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ParameterChangeError(f"{where}: {name} = {value!r} must be a finite number")
    return x


def tunable_variable(name: Any, where: str) -> interface.Variable:
    """The interface variable of a tunable parameter; a fixed or unknown name raises, naming it."""
    if not isinstance(name, str) or name not in _VARIABLES:
        import difflib  # only for the message of a name that is not known

        close = difflib.get_close_matches(str(name), sorted(TUNABLE), n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ParameterChangeError(f"{where}: unknown parameter {name!r}: name a tunable FMU parameter such as "
                                   f"platform.mass, friction.prismatic, variant or infeasible_pose_policy "
                                   f"(`stewart platforms reference` lists the platform's){hint}")
    if name not in TUNABLE:
        raise ParameterChangeError(f"{where}: parameter {name} is fixed (variability \"fixed\": the geometry, "
                                   "home.* and estimate_derivatives cannot change during a run)")
    return TUNABLE[name]


def fmi_value(name: str, value: Any, where: str) -> float | int:
    """The value the FMU gets for parameter ``name``: a float for a Real, the code for an Integer
    (a name or a code).  Raises :class:`ParameterChangeError` naming ``where`` and the value."""
    var = tunable_variable(name, where)
    if var.type == "Integer":
        return _enum_code(name, value, where)
    return _real(value, where, name)


def display(name: str, value: float | int) -> str | float:
    """A value as the logs show it: the name of a variant or policy code, a Real as it is."""
    return ENUMS[name][int(value)] if name in ENUMS else float(value)


@dataclass(frozen=True)
class SetRequest:
    """One parameter change as the user asked for it: at ``t_s`` [s of sim time] set ``name`` to
    ``value`` (text from the command line, a TOML value from a file); ``source`` says where it
    was given (``--set 0.5:platform.mass=120``, ``traj.toml: set[1]``), for messages."""

    t_s: float
    name: str
    value: Any
    source: str


def parse_set_option(text: str) -> SetRequest:
    """``TIME:NAME=VALUE`` (``--set``) as a :class:`SetRequest`; a malformed one raises, naming it."""
    where = f"--set {text}"
    head, sep, value = text.partition("=")
    time_text, colon, name = head.partition(":")
    if not sep or not colon or not name.strip() or not value.strip():
        raise ParameterChangeError(f"{where}: expected TIME:NAME=VALUE, e.g. 0.5:platform.mass=120")
    return SetRequest(_time(time_text, where), name.strip(), value.strip(), where)


def set_requests_from_table(entries: Any, where: str) -> list[SetRequest]:
    """The ``[[set]]`` tables of a trajectory TOML (each ``t``, ``name``, ``value``) as requests."""
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise ParameterChangeError(f"{where}: set must be [[set]] tables, each with t, name and value")
    out = []
    for i, entry in enumerate(entries, start=1):
        label = f"{where}: set[{i}]"
        missing = [k for k in ("t", "name", "value") if k not in entry]
        extra = sorted(set(entry) - {"t", "name", "value"})
        if missing or extra:
            raise ParameterChangeError(f"{label}: {'missing ' + missing[0] if missing else 'unknown key ' + extra[0]}"
                                       " (a [[set]] table holds t [s], name and value)")
        out.append(SetRequest(_time(entry["t"], label), str(entry["name"]), entry["value"], label))
    return out


def _time(value: Any, where: str) -> float:
    try:
        t = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        t = math.nan
    if not math.isfinite(t):
        raise ParameterChangeError(f"{where}: the time {value!r} is not a finite number of seconds")
    return t


@dataclass(frozen=True)
class ParamChange:
    """One applied parameter change, and its event in the logs.

    step: index k of the communication point it is applied before; t_s: t_k = k h [s];
    requested_t_s: the TIME asked for; name: FMU parameter; old/new: the FMU values before and
    after (a float, or the code of a variant/policy); unit: the parameter's (``""`` for none);
    source: where it was asked for.
    """

    step: int
    t_s: float
    requested_t_s: float
    name: str
    old: float | int
    new: float | int
    unit: str
    source: str

    #: log level of the event (a status event's is INFO or WARN)
    level = "INFO"
    #: the Log message's ``name`` in run.mcap's /events
    origin = "stewart.parameters"

    @property
    def is_integer(self) -> bool:
        return TUNABLE[self.name].type == "Integer"

    @property
    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return (f"t = {self.t_s:.4f} s: parameter {self.name} {display(self.name, self.old)!s} -> "
                f"{display(self.name, self.new)!s}{unit} ({self.source})")

    def as_dict(self) -> dict[str, Any]:
        """JSON form (metadata, summary.json): old/new as :func:`display` gives them."""
        return {"t_s": self.t_s, "step": self.step, "requested_t_s": self.requested_t_s, "name": self.name,
                "old": display(self.name, self.old), "new": display(self.name, self.new), "unit": self.unit,
                "source": self.source}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ParamChange:
        """Inverse of :meth:`as_dict` (a recorded change, for the replay); raises on a bad entry."""
        name = str(d["name"])
        where = f"recorded change {d!r}"
        return cls(int(d["step"]), float(d["t_s"]), float(d["requested_t_s"]), name,
                   fmi_value(name, d["old"], where), fmi_value(name, d["new"], where), str(d["unit"]),
                   str(d["source"]))


@dataclass(frozen=True)
class ChangePoint:
    """The changes applied before step ``step``, and the platform parameters in effect after them:
    ``params``, validated once by :func:`plan_changes` (the one form the run hands on: its flat
    form is the FMU's values, cached in it)."""

    step: int
    changes: tuple[ParamChange, ...]
    params: sc.PlatformParams       # every platform parameter after this point's changes
    variant: str
    policy: int


@dataclass(frozen=True)
class Schedule:
    """The planned changes of a run, by communication point (in step order)."""

    points: tuple[ChangePoint, ...] = ()

    @property
    def changes(self) -> list[ParamChange]:
        return [c for p in self.points for c in p.changes]

    def at(self, step: int) -> ChangePoint | None:
        for p in self.points:
            if p.step == step:
                return p
        return None

    def next_step(self, after: int) -> int | None:
        """The first change point with a step > ``after`` (None if there is none)."""
        return next((p.step for p in self.points if p.step > after), None)

    def spans(self, n_steps: int) -> list[tuple[int, int, ChangePoint | None]]:
        """(first step, end step, the change point that starts it -- None at the start) of the spans
        of constant parameters of a run of ``n_steps`` steps."""
        points = list(self.points)
        starts: list[tuple[int, ChangePoint | None]] = [(0, None)] if not points or points[0].step > 0 else []
        starts += [(p.step, p) for p in points]
        return [(a, starts[i + 1][0] if i + 1 < len(starts) else n_steps, p) for i, (a, p) in enumerate(starts)]

    def as_list(self) -> list[dict[str, Any]]:
        return [c.as_dict() for c in self.changes]


def step_at(t_s: float, step_size: float) -> int:
    """Index of the first communication point t_k = k h >= ``t_s`` (within TIME_TOLERANCE h)."""
    return max(0, math.ceil(t_s / step_size - TIME_TOLERANCE))


def plan_changes(requests: list[SetRequest], params: sc.PlatformParams, variant: str, policy: int,
                 step_size: float, n_steps: int) -> Schedule:
    """Check ``requests`` against a run of ``n_steps`` steps of ``step_size`` [s] that starts with the
    platform parameters ``params``, ``variant`` (name) and ``policy`` (code), and order them into a
    :class:`Schedule`.  The parameters after each point are validated here, once (a point that
    changes only ``variant`` or the policy keeps the previous point's).  Raises
    :class:`ParameterChangeError`: one line naming the request and what is wrong (see the module
    docstring)."""
    last_t = (n_steps - 1) * step_size
    timed: list[tuple[int, int, SetRequest, float | int]] = []
    for order, req in enumerate(requests):
        value = fmi_value(req.name, req.value, req.source)
        if req.t_s < 0.0:
            raise ParameterChangeError(f"{req.source}: the time {req.t_s:g} s is before the run starts (t = 0)")
        k = step_at(req.t_s, step_size)
        if k >= n_steps:
            raise ParameterChangeError(f"{req.source}: the time {req.t_s:g} s is after the run's last communication "
                                       f"point t = {last_t:.6g} s ({n_steps} steps of {step_size:g} s)")
        timed.append((k, order, req, value))
    timed.sort(key=lambda x: (x[0], x[1]))
    state: dict[str, float | int] = {**sc.flatten_params(params), "variant": VARIANT_NAMES.index(variant),
                                     "infeasible_pose_policy": policy}
    points: list[ChangePoint] = []
    i = 0
    while i < len(timed):
        k = timed[i][0]
        group = [x for x in timed[i:] if x[0] == k]
        i += len(group)
        seen: dict[str, str] = {}
        changes = []
        for _, _, req, value in group:
            if req.name in seen:
                raise ParameterChangeError(f"{req.source}: {req.name} is already set at the same communication "
                                           f"point t = {k * step_size:.6g} s by {seen[req.name]}")
            seen[req.name] = req.source
            unit = TUNABLE[req.name].unit or ""
            changes.append(ParamChange(k, k * step_size, req.t_s, req.name, state[req.name], value, unit, req.source))
            state[req.name] = value
        if not all(c.is_integer for c in changes):
            try:
                params = sc.unflatten_params({s.name: float(state[s.name]) for s in sc.PARAM_SPECS},
                                             name=params.name, description=params.description)
            except sc.ParameterError as exc:
                # the request that set the parameter named, or all of this point's when the rule spans
                # several (e.g. the home pose outside a changed stroke)
                blamed = [c.source for c in changes if c.name == exc.field or c.name.startswith(f"{exc.field}.")] \
                    or [c.source for c in changes]
                raise ParameterChangeError(f"{'; '.join(blamed)}: {exc} (the FMU would refuse it)") from None
        points.append(ChangePoint(k, tuple(changes), params, VARIANT_NAMES[int(state["variant"])],
                                  int(state["infeasible_pose_policy"])))
    return Schedule(tuple(points))
