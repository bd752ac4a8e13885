"""pythonfmu slave of the StewartPlatform FMU: inverse dynamics of a 6-UPS Stewart platform.

The variables (names, units, value references) come from :mod:`stewart_platform_interface`.
Outputs are direct feedthrough: setting an input marks the outputs stale and the next get
recomputes them with :func:`stewart_core.inverse_dynamics`, so a master reads the outputs of the
inputs it has just set, without a one-step lag.  ``do_step`` only checks the call, evaluates if
needed and advances time (and the derivative-estimation history).

No exception may leave a method that pythonfmu calls from C: pythonfmu turns it into fmi2Fatal and
destroys the instance.  Every entry point therefore catches, logs through :meth:`log` with the
status the call should have, and returns.  The FMU's binary shim (``fmu/shim``) returns the worst
status logged during a call as the call's FMI status; without the shim, ``do_step`` still returns
fmi2Discard by returning False.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import stewart_platform_derivatives as deriv
import stewart_platform_interface as spi
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

import stewart_core as sc

_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}
#: status flag of a non-finite result from finite inputs
_NON_FINITE = sc.Status.NON_FINITE
#: first line of a serialized state; then the GUID, the SHA-256 of the JSON body, the body
_STATE_MAGIC = b"stewart-fmu pythonfmu state 1\n"
#: instance modes a restored FMU state may carry
_MODES = ("instantiated", "initialization", "stepping", "invalid", "terminated")


#: Input value references read when the FMU estimates the derivatives: pose (0-5), f_ext, m_ext (18-23).
_INPUTS_USED_WHEN_ESTIMATING = (*range(0, 6), *range(18, 24))


def _fnv1a64(data: bytes) -> int:
    """FNV-1a 64-bit hash (the status shim computes the same in C)."""
    h = 0xCBF29CE484222325
    for byte in data:
        h = ((h ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


class StewartPlatform(Fmi2Slave):
    """FMI 2.0 co-simulation slave; see the module docstring and the FMU section of README.md."""

    author = "stewart-fmu"
    description = ("Inverse dynamics of a 6-UPS Stewart platform (Newton-Euler, Pedrammehr & "
                   "Mahboubkhah): actuator forces and joint reactions for a prescribed pose trajectory")
    version = "0.1.0"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = spi.MODEL_IDENTIFIER
        self._spec = spi.variables()
        n_in, n_out = spi.N_INPUTS, spi.N_REAL_OUTPUTS
        # Value storage indexed by value reference (= index in the interface table).
        self._val: list = [v.start if v.start is not None else 0.0 for v in self._spec]
        self._first_param = n_in
        self._out0 = len(self._spec) - 1 - n_out          # first Real output
        self._status_vr = len(self._spec) - 1
        self._variant_vr = next(i for i, v in enumerate(self._spec) if v.kind == "variant")
        self._estimate_vr = next(i for i, v in enumerate(self._spec) if v.kind == "estimate")
        self._policy_vr = next(i for i, v in enumerate(self._spec) if v.kind == "policy")
        self._param_names = [(i, v.name) for i, v in enumerate(self._spec) if v.kind == "param"]
        for i in range(self._out0, self._status_vr):
            self._val[i] = math.nan                       # no valid output yet
        self._val[self._status_vr] = 0
        self._last_checked: dict[str, list] = {}   # per type: the last value-reference list that passed
        self._is_type = {t: bytes(v.type == t for v in self._spec) for t in ("Real", "Integer", "Boolean")}
        self._mode = "instantiated"    # -> initialization -> stepping | invalid -> terminated
        self._time = 0.0               # current communication point [s]
        self._history: list = []       # accepted (t, pose) points for derivative estimation
        self._last_start = -math.inf   # start of the last accepted step [s]
        self._last_pushed = False      # did that step add a history point?
        self._discarded_at = None      # communication point of the last discarded step
        self._dirty = True             # outputs stale w.r.t. inputs/time
        self._params: sc.PlatformParams | None = None
        self._variant = sc.Variant.FULL
        self._eval_ok = False          # did the last evaluation succeed?
        self._eval_message = ""
        for vr, v in enumerate(self._spec):
            self.register_variable(self._make_variable(vr, v), nested=False)

    # ------------------------------------------------------------------ registration

    def _make_variable(self, vr: int, v: spi.Variable):
        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean}[v.type]
        kw = dict(causality=_CAUSALITY[v.causality], variability=_VARIABILITY[v.variability],
                  description=v.description)

        def getter(vr=vr):
            return self._get_values([vr])[0]

        def setter(value, vr=vr):
            self._set_values([vr], [value], v.type)

        return cls(v.name, getter=getter, setter=setter if v.causality != "output" else None, **kw)

    # ------------------------------------------------------------------ FMI life cycle

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self._time = float(start_time)
        except Exception as exc:  # noqa: BLE001 -- never let an exception reach pythonfmu
            self._error(f"setupExperiment: {exc}")

    def enter_initialization_mode(self):
        if self._mode != "instantiated":
            self._error(f"enterInitializationMode called in state '{self._mode}'")
            return
        self._mode = "initialization"

    def exit_initialization_mode(self):
        try:
            if self._mode != "initialization":
                self._error(f"exitInitializationMode called in state '{self._mode}' "
                            "(call enterInitializationMode first)")
                return
            if self._build_params():
                self._mode = "stepping"
                # Evaluated lazily at the first get: an invalid start pose is then reported by that
                # fmi2GetReal (fmi2Discard) instead of failing the initialization.
                self._dirty = True
            else:
                self._mode = "invalid"
        except Exception as exc:  # noqa: BLE001
            self._mode = "invalid"
            self._error(f"exitInitializationMode: unexpected {type(exc).__name__}: {exc}")

    def do_step(self, current_time, step_size):
        try:
            return self._do_step(float(current_time), float(step_size))
        except Exception as exc:  # noqa: BLE001
            self._error(f"doStep: unexpected {type(exc).__name__}: {exc}")
            return False

    def terminate(self):
        self._mode = "terminated"

    # ------------------------------------------------------------------ stepping

    def _do_step(self, t: float, h: float) -> bool:
        if self._mode != "stepping":
            why = ("the parameters are invalid" if self._mode == "invalid"
                   else f"the FMU is in state '{self._mode}'; call exitInitializationMode first")
            self._error(f"doStep(currentCommunicationPoint={t!r}, communicationStepSize={h!r}) "
                        f"rejected: {why}")
            return False
        if not (h > 0.0 and math.isfinite(h)):
            self._error(f"doStep rejected: communicationStepSize = {h!r} must be a finite number > 0")
            return False
        if not math.isfinite(t) or t < self._last_start:
            last = self._last_start if math.isfinite(self._last_start) else None
            self._error(f"doStep rejected: currentCommunicationPoint = {t!r} does not follow the last "
                        f"accepted communication point {last!r}")
            return False
        if t == self._last_start:
            # the master repeats the last accepted step (another FMU discarded it): roll back
            if self._last_pushed:
                self._history.pop()
            self._last_pushed = False
            self._last_start = self._history[-1][0] if self._history else -math.inf
            self._dirty = True
        if t != self._time:
            # A master may continue past a discarded step; the new point is where inputs apply.
            self._time = t
            self._dirty = True
        if self._dirty:
            self._evaluate()
        estimating = self._val[self._estimate_vr]
        if not self._eval_ok:
            # Discard, unless the master repeats a discarded step unchanged: masters that retry
            # blindly would loop forever (fmpy's simulate_fmu) or stop at a warning (fmusim), so the
            # repeat is accepted with fmi2OK and the outputs held; the discard before it was the report.
            repeat = t == self._discarded_at
            policy = self._val[self._policy_vr]
            if policy != 0 or repeat:
                again = " (repeated after a discard)" if policy == 0 else ""
                report = self._warning if policy == 1 else self._held
                report(f"doStep at t = {t!r} accepted with the last valid outputs held{again}: {self._eval_message}")
                self._discarded_at = None
                self._last_start, self._last_pushed = t, False
                self._time = t + h
                self._dirty = self._dirty or bool(estimating)
                return True
            self._discard(f"doStep at t = {t!r} discarded: {self._eval_message}")
            self._discarded_at = t
            return False
        self._discarded_at = None
        deriv.push(self._history, t, tuple(self._val[0:6]))
        self._last_start, self._last_pushed = t, True
        self._time = t + h
        if estimating:
            self._dirty = True     # the estimates depend on the time and the history
        return True

    # ------------------------------------------------------------------ parameters

    def _build_params(self) -> bool:
        variant = self._val[self._variant_vr]
        if not (isinstance(variant, int) and 0 <= variant < len(spi.VARIANTS)):
            self._error(f"invalid parameter variant = {variant!r}: must be one of "
                        + ", ".join(f"{v.code} ({v.name})" for v in spi.VARIANTS))
            return False
        policy = self._val[self._policy_vr]
        if not (isinstance(policy, int) and 0 <= policy < len(spi.POLICIES)):
            self._error(f"invalid parameter infeasible_pose_policy = {policy!r}: must be one of "
                        + ", ".join(f"{i} ({n})" for i, (n, _) in enumerate(spi.POLICIES)))
            return False
        flat = {name: self._val[vr] for vr, name in self._param_names}
        try:
            self._params = sc.unflatten_params(flat, name="fmu")
        except sc.ParameterError as exc:
            self._error(f"{exc} [parameter {exc.field}]")
            return False
        self._variant = sc.Variant(spi.VARIANTS[variant].name)
        return True

    # ------------------------------------------------------------------ evaluation

    def _evaluate(self) -> bool:
        """Recompute the outputs for the current inputs; on failure keep the last valid outputs,
        set ``status`` and log with fmi2Discard.  Returns whether the outputs are valid."""
        if self._params is None:
            return False
        val = self._val
        self._dirty = False
        pose = tuple(val[0:6])
        # with estimate_derivatives the pose_dot/pose_ddot inputs (6..17) are ignored, so not checked
        checked = _INPUTS_USED_WHEN_ESTIMATING if val[self._estimate_vr] else range(spi.N_INPUTS)
        bad = None
        # fast path, every step: a finite sum means every input is finite; else find the culprit
        if not math.isfinite(sum([val[i] for i in checked])):
            bad = next((i for i in checked if not math.isfinite(val[i])), None)
        if bad is not None:
            return self._fail(sc.Status.INVALID_INPUT,
                              f"input {self._spec[bad].name} = {val[bad]!r} is not a finite number")
        if val[self._estimate_vr]:
            pose_dot, pose_ddot = deriv.estimate(self._time, pose, self._history)
        else:
            pose_dot, pose_ddot = val[6:12], val[12:18]
        try:
            r = sc.inverse_dynamics(self._params, pose, pose_dot, pose_ddot, val[18:21], val[21:24],
                                    self._variant)
        except sc.InputError as exc:    # e.g. an estimated derivative overflowed
            return self._fail(sc.Status.INVALID_INPUT, str(exc))
        if r.status:
            return self._fail(r.status, self._explain(r, pose))
        out = spi.output_values(r)
        if not math.isfinite(sum(out)):      # never OK with a non-finite output
            return self._fail(_NON_FINITE, self._explain_non_finite(out, pose))
        val[self._out0:self._status_vr] = out
        val[self._status_vr] = 0
        self._eval_ok = True
        return True

    def _fail(self, flags: int, message: str) -> bool:
        self._val[self._status_vr] = int(flags)
        self._eval_ok = False
        self._eval_message = message
        # a warning with the warning policy, and for a discarded step that the master repeats
        # fmi2OK with the hold policy and for a discarded step that the master repeats unchanged
        held = self._val[self._policy_vr] == 2 or self._time == self._discarded_at
        report = self._held if held else self._warning if self._val[self._policy_vr] == 1 else self._discard
        report(f"t = {self._time!r}: {message}; outputs keep their last valid values, status = {int(flags)}")
        return False

    def _explain_non_finite(self, out, pose) -> str:
        return f"non-finite result: {self._non_finite_part(out)} at {self._pose_text(pose)}{self._other_inputs()}"

    def _non_finite_part(self, out) -> str:
        names = [v.name for v in self._spec[self._out0:self._status_vr]]
        bad = next((i for i, x in enumerate(out) if not math.isfinite(x)), None)
        return "a result overflowed" if bad is None else f"{names[bad]} = {out[bad]!r} from finite inputs"

    def _other_inputs(self) -> str:
        """The non-zero inputs besides the pose (a huge one may be why a result overflowed)."""
        return "".join(f", {self._spec[i].name} = {self._val[i]!r}" for i in range(6, spi.N_INPUTS)
                       if self._val[i] != 0.0)

    @staticmethod
    def _pose_text(pose) -> str:
        return ", ".join(f"pose.{k} = {x!r}" for k, x in zip(spi.POSE_AXES, pose, strict=True))

    def _explain(self, r, pose) -> str:
        """Name the input pose and the quantity that made the pose invalid."""
        p = self._params
        pose_text = self._pose_text(pose)
        parts = []
        if r.status & sc.Status.STROKE_LIMIT:
            for i, length in enumerate(r.leg_length_m.tolist()):
                if not p.stroke_min_m <= length <= p.stroke_max_m:
                    parts.append(f"leg_length[{i + 1}] = {length:.9g} m outside the stroke "
                                 f"[{p.stroke_min_m:g}, {p.stroke_max_m:g}] m")
        if r.status & sc.Status.NEAR_SINGULAR:
            parts.append(f"{self._singular_leg(r)} (universal-joint singularity, limit "
                         f"{sc.UJOINT_MIN_SIN:g})")
        if r.status & sc.Status.ILL_CONDITIONED:
            parts.append(f"jacobian_cond = {float(r.jacobian_cond):.6g} > {sc.JACOBIAN_MAX_COND:g} "
                         "(near a singular pose)")
        if r.status & _NON_FINITE:
            parts.append(self._non_finite_part(spi.output_values(r)))
        flags = sc.vocabulary.status_text(r.status)
        others = self._other_inputs() if r.status & _NON_FINITE else ""
        return f"{flags}: " + "; ".join(parts) + f" at {pose_text}{others}"

    def _singular_leg(self, r) -> str:
        p = self._params
        worst, worst_i = math.inf, 0
        for i in range(sc.N_LEGS):
            d = [a - b for a, b in zip(r.platform_joints_m[i].tolist(), p.base_joints_m[i].tolist(),
                                       strict=True)]
            n = math.sqrt(sum(x * x for x in d)) or 1.0
            u = p.base_axes[i].tolist()
            c = (d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0])
            s = math.sqrt(sum(x * x for x in c)) / n
            if s < worst:
                worst, worst_i = s, i
        return f"leg {worst_i + 1}: |n x u| = {worst:.6g}"

    # ------------------------------------------------------------------ get / set

    def _get_values(self, vrs):
        if self._dirty and self._mode in ("stepping", "initialization"):
            out0 = self._out0
            if any(vr >= out0 for vr in vrs):
                # In initialization mode the outputs are initial unknowns: masters (e.g. to
                # propagate start values across connections) may read them before
                # exitInitializationMode, so evaluate with the parameters set so far.
                if self._mode == "stepping" or self._params is not None or self._build_params():
                    self._evaluate()
        val = self._val
        return [val[vr] for vr in vrs]

    def _set_values(self, vrs, values, type_name: str) -> None:
        val, spec = self._val, self._spec
        for vr, value in zip(vrs, values, strict=True):
            if vr < spi.N_INPUTS:
                val[vr] = float(value)
                self._dirty = True
                continue
            v = spec[vr]
            if v.causality == "output":
                self._error(f"cannot set output {v.name}")
            elif self._mode not in ("instantiated", "initialization"):
                self._error(f"cannot set parameter {v.name} = {value!r} after initialization "
                            "(variability fixed)")
            else:
                self._store_parameter(vr, v, value)

    def _store_parameter(self, vr: int, v, value) -> None:
        """Store a parameter before initialization ends; the platform is rebuilt from them lazily."""
        val = self._val
        self._params = None
        self._dirty = True
        if v.type == "Boolean":
            val[vr] = bool(value)
        elif v.type in ("Integer", "Enumeration"):
            val[vr] = int(value)
        else:
            val[vr] = float(value)

    def _checked(self, vrs, type_name: str, what: str) -> bool:
        # masters repeat the same value-reference list every step: remember the last valid one
        if vrs == self._last_checked.get(type_name):
            return True
        mask = self._is_type[type_name]
        n = len(mask)
        bad = next((vr for vr in vrs if not (0 <= vr < n and mask[vr])), None)
        if bad is None:
            self._last_checked[type_name] = list(vrs)
            return True
        self._error(f"{what}: value reference {bad} is not a {type_name} variable of this FMU")
        return False

    def get_real(self, vrs):
        try:
            if self._checked(vrs, "Real", "fmi2GetReal"):
                return [float(x) for x in self._get_values(vrs)]
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2GetReal: unexpected {type(exc).__name__}: {exc}")
        return [math.nan] * len(vrs)

    def get_integer(self, vrs):
        try:
            if self._checked(vrs, "Integer", "fmi2GetInteger"):
                return [int(x) for x in self._get_values(vrs)]
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2GetInteger: unexpected {type(exc).__name__}: {exc}")
        return [0] * len(vrs)

    def get_boolean(self, vrs):
        try:
            if self._checked(vrs, "Boolean", "fmi2GetBoolean"):
                return [bool(x) for x in self._get_values(vrs)]
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2GetBoolean: unexpected {type(exc).__name__}: {exc}")
        return [False] * len(vrs)

    def get_string(self, vrs):
        self._error("fmi2GetString: this FMU has no String variables")
        return [""] * len(vrs)

    def set_real(self, vrs, values):
        try:
            if self._checked(vrs, "Real", "fmi2SetReal"):
                self._set_values(vrs, values, "Real")
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2SetReal: unexpected {type(exc).__name__}: {exc}")

    def set_integer(self, vrs, values):
        try:
            if self._checked(vrs, "Integer", "fmi2SetInteger"):
                self._set_values(vrs, values, "Integer")
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2SetInteger: unexpected {type(exc).__name__}: {exc}")

    def set_boolean(self, vrs, values):
        try:
            if self._checked(vrs, "Boolean", "fmi2SetBoolean"):
                self._set_values(vrs, values, "Boolean")
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2SetBoolean: unexpected {type(exc).__name__}: {exc}")

    def set_string(self, vrs, values):
        self._error("fmi2SetString: this FMU has no String variables")

    # ------------------------------------------------------------------ FMU state

    def _get_fmu_state(self):
        # Plain JSON-compatible data (pythonfmu serializes it with json); the immutable
        # PlatformParams are rebuilt from the parameter values on restore.
        try:
            return {"format": "stewart-fmu state 1", "guid": self._guid(), "val": list(self._val), "mode": self._mode,
                    "time": self._time, "history": [[t, list(q)] for t, q in self._history],
                    "last_start": self._last_start if math.isfinite(self._last_start) else None,
                    "last_pushed": self._last_pushed, "discarded_at": self._discarded_at,
                    "dirty": self._dirty, "eval_ok": self._eval_ok,
                    "eval_message": self._eval_message}
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2GetFMUstate: unexpected {type(exc).__name__}: {exc}")
            return {}

    def _checked_state(self, state) -> dict:
        """The fields of ``state`` after checking every one; raises ValueError naming the problem.
        Nothing of the instance is touched."""
        if isinstance(state, dict) and state.get("format") == "rejected":
            raise ValueError(state.get("why", "unreadable bytes"))
        if not isinstance(state, dict) or state.get("format") != "stewart-fmu state 1":
            raise ValueError("not a StewartPlatform FMU state (format 1)")
        if state.get("guid") != self._guid():
            raise ValueError(f"written by another FMU (GUID {state.get('guid')!r}, this FMU is {self._guid()!r})")
        val = state["val"]
        if not isinstance(val, list) or len(val) != len(self._spec):
            raise ValueError(f"state has {len(val) if isinstance(val, list) else '?'} values, "
                             f"expected {len(self._spec)}")
        for v, x in zip(self._spec, val, strict=True):
            ok = {"Real": isinstance(x, float | int) and not isinstance(x, bool),
                  "Integer": isinstance(x, int) and not isinstance(x, bool),
                  "Boolean": isinstance(x, bool)}[v.type]
            if not ok:
                raise ValueError(f"{v.name} = {x!r} is not a {v.type} value")
        if state["mode"] not in _MODES:
            raise ValueError(f"mode {state['mode']!r} is not one of {', '.join(_MODES)}")
        time = float(state["time"])
        history = [(float(t), tuple(float(c) for c in q)) for t, q in state["history"]]
        times = [t for t, _ in history]
        if (not math.isfinite(time) or len(history) > 3 or any(len(q) != 6 for _, q in history)
                or any(not (a < b) for a, b in zip(times, [*times[1:], time], strict=True))):
            raise ValueError("inconsistent time or derivative history")
        last = state["last_start"]
        fields = {"val": [float(x) if v.type == "Real" else x for v, x in zip(self._spec, val, strict=True)],
                  "mode": state["mode"], "time": time, "history": history,
                  "last_start": -math.inf if last is None else float(last),
                  "last_pushed": bool(state["last_pushed"]),
                  "discarded_at": None if state["discarded_at"] is None else float(state["discarded_at"]),
                  "dirty": bool(state["dirty"]),
                  "eval_ok": bool(state["eval_ok"]), "eval_message": str(state["eval_message"])}
        params = None
        if fields["mode"] in ("stepping", "terminated"):
            flat = {name: fields["val"][vr] for vr, name in self._param_names}
            try:
                params = sc.unflatten_params(flat, name="fmu")
            except sc.ParameterError as exc:
                raise ValueError(str(exc)) from None
            if not (0 <= fields["val"][self._variant_vr] < len(spi.VARIANTS)
                    and 0 <= fields["val"][self._policy_vr] < len(spi.POLICIES)):
                raise ValueError("invalid variant or infeasible_pose_policy")
        fields["params"] = params
        return fields

    def _guid(self) -> str:
        """The GUID in this FMU's modelDescription.xml (resources/../), '' if unreadable."""
        try:
            text = (Path(self.resources).parent / "modelDescription.xml").read_text(encoding="utf-8")
            return re.search(r'guid="([^"]*)"', text).group(1)
        except (OSError, TypeError, AttributeError):
            return ""

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        # pythonfmu calls this on the class: no instance here.  Layout: magic line, GUID line,
        # FNV-1a 64 of the JSON body (16 hex digits) line, body.  The status shim checks the same
        # header before pythonfmu parses anything (fmi2DeSerializeFMUstate -> fmi2Error).
        body = json.dumps(state).encode("utf-8")
        return _STATE_MAGIC + str(state.get("guid", "")).encode() + b"\n" + f"{_fnv1a64(body):016x}\n".encode() + body

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        """Parse serialized bytes; bytes that fail a check become a marker that fmi2SetFMUstate
        rejects with fmi2Error (this static method cannot log, and must never raise into pythonfmu)."""
        try:
            data = bytes(data)
            if not data.startswith(_STATE_MAGIC):
                raise ValueError("not a StewartPlatform FMU state (bad magic or version)")
            guid, digest, body = data[len(_STATE_MAGIC):].split(b"\n", 2)
            if f"{_fnv1a64(body):016x}".encode() != digest:
                raise ValueError("checksum mismatch (corrupted bytes)")
            state = json.loads(body.decode("utf-8"))
            if not isinstance(state, dict) or state.get("guid") != guid.decode():
                raise ValueError("header and body disagree")
            return state
        except Exception as exc:  # noqa: BLE001
            return {"format": "rejected", "why": f"{type(exc).__name__}: {exc}"}

    def _set_fmu_state(self, state):
        try:
            fields = self._checked_state(state)
        except Exception as exc:  # noqa: BLE001 -- any malformed state is an error, never applied
            self._error(f"fmi2SetFMUstate: rejected FMU state ({type(exc).__name__}: {exc}); the instance "
                        "is unchanged")
            return
        # every check passed: apply all at once
        self._val = fields["val"]
        self._mode = fields["mode"]
        self._time = fields["time"]
        self._history = list(fields["history"])
        self._last_start, self._last_pushed = fields["last_start"], fields["last_pushed"]
        self._discarded_at = fields["discarded_at"]
        self._dirty, self._eval_ok, self._eval_message = fields["dirty"], fields["eval_ok"], fields["eval_message"]
        self._params = fields["params"]
        if self._params is not None:
            self._variant = sc.Variant(spi.VARIANTS[self._val[self._variant_vr]].name)

    # ------------------------------------------------------------------ logging

    def _error(self, msg: str) -> None:
        # FMI 2.0 logger messages are printf formats: escape '%'
        self.log(msg.replace("%", "%%"), Fmi2Status.error)

    def _discard(self, msg: str) -> None:
        self.log(msg.replace("%", "%%"), Fmi2Status.discard)

    def _warning(self, msg: str) -> None:
        self.log(msg.replace("%", "%%"), Fmi2Status.warning)

    def _held(self, msg: str) -> None:
        # infeasible_pose_policy = 2: the call returns fmi2OK; the message is a warning by category
        self.log(msg.replace("%", "%%"), Fmi2Status.ok, "logStatusWarning")
