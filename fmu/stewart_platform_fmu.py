"""pythonfmu slave of the StewartPlatform FMU: the model (inverse dynamics of a 6-UPS Stewart platform).

The variables (names, units, value references) come from :mod:`stewart_platform_interface`; the
FMI side (state machine, value store, type checks, FMU states, logging) is
:class:`stewart_platform_framework.FmiSlave`, which this class completes with the model hooks, as
the native build's ``stewart_model.c`` completes ``fmu_framework.c``.

Outputs are direct feedthrough: setting an input marks the outputs stale and the next get
recomputes them with :func:`stewart_core.inverse_dynamics`, so a master reads the outputs of the
inputs it has just set, without a one-step lag.  ``do_step`` only checks the communication point,
evaluates if needed and advances time (and the derivative-estimation history).
"""

from __future__ import annotations

import math

import stewart_platform_derivatives as deriv
import stewart_platform_interface as spi
from stewart_platform_framework import FmiSlave

import stewart_core as sc

#: status flag of a non-finite result from finite inputs
_NON_FINITE = sc.Status.NON_FINITE
#: Input value references read when the FMU estimates the derivatives: pose (0-5), f_ext, m_ext (18-23).
_INPUTS_USED_WHEN_ESTIMATING = (*range(0, 6), *range(18, 24))


class StewartPlatform(FmiSlave):
    """FMI 2.0 co-simulation slave; see the module docstring and docs/fmu.md."""

    author = "stewart-fmu"
    description = ("Inverse dynamics of a 6-UPS Stewart platform (Newton-Euler, Pedrammehr & "
                   "Mahboubkhah): actuator forces and joint reactions for a prescribed pose trajectory")
    version = "0.1.0"
    license = "MIT"
    model_identifier = spi.MODEL_IDENTIFIER

    def __init__(self, **kwargs):
        super().__init__(spi.variables(), spi.N_INPUTS, **kwargs)
        self.modelName = spi.MODEL_IDENTIFIER
        spec = self._spec
        self._status_vr = len(spec) - 1                  # the Integer status, after the Real outputs
        self._variant_vr = next(i for i, v in enumerate(spec) if v.kind == "variant")
        self._estimate_vr = next(i for i, v in enumerate(spec) if v.kind == "estimate")
        self._policy_vr = next(i for i, v in enumerate(spec) if v.kind == "policy")
        self._param_names = [(i, v.name) for i, v in enumerate(spec) if v.kind == "param"]
        for i in range(self._out0, self._status_vr):
            self._val[i] = math.nan                       # no valid output yet
        self._val[self._status_vr] = 0
        self._time = 0.0               # current communication point [s]
        self._history: list = []       # accepted (t, pose) points for derivative estimation
        self._last_start = -math.inf   # start of the last accepted step [s]
        self._last_pushed = False      # did that step add a history point?
        self._discarded_at = None      # point of the last discarded step, None if none or changed since
        self._segment_start = None     # point where the current run of held steps began
        self._segment_steps = 0        # steps accepted with held outputs since then
        self._have_valid = False       # do the outputs hold a valid evaluation (else the home solution)?
        self._dirty = True             # outputs stale w.r.t. inputs/time
        self._params: sc.PlatformParams | None = None
        self._variant = sc.Variant.FULL
        self._eval_ok = False          # did the last evaluation succeed?
        self._eval_message = ""

    # ------------------------------------------------------------------ framework hooks

    def model_setup(self, start_time: float) -> None:
        self._time = start_time

    def model_exit_initialization(self) -> bool:
        # Evaluated lazily at the first get: an invalid start pose gives held outputs (the home
        # solution) and status, reported by the first doStep, instead of failing the initialization.
        if not self._build_params():
            return False
        self._dirty = True
        return True

    def model_inputs_changed(self) -> None:
        self._dirty = True

    def model_parameters_changed(self) -> None:
        # the platform is rebuilt from the parameter values lazily
        self._params = None
        self._dirty = True

    def model_values_changed(self) -> None:
        # new values at a discarded point are evaluated and reported anew
        self._discarded_at = None

    def model_tune(self) -> bool:
        return self._build_params("tunable parameter change rejected, the parameters keep their values: ")

    def model_refresh(self) -> None:
        # In initialization mode the outputs are initial unknowns: masters (e.g. to propagate start
        # values across connections) may read them before exitInitializationMode, so evaluate with
        # the parameters set so far.
        if self._dirty and self._mode in ("stepping", "initialization", "terminated"):
            if self._mode != "initialization" or self._params is not None or self._build_params():
                self._evaluate()

    # ------------------------------------------------------------------ stepping

    def model_do_step(self, t: float, h: float) -> bool:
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
            # Discard, unless the master repeats a step this FMU discarded with nothing changed:
            # masters that retry blindly would loop forever (fmpy's simulate_fmu) or stop at a
            # warning (fmusim), so that repeat is accepted with fmi2OK and the outputs held; the
            # discard was the report.
            repeat = t == self._discarded_at
            policy = self._val[self._policy_vr]
            if policy == 0 and not repeat:
                self._discard(f"doStep at t = {t!r} discarded: {self._eval_message}")
                self._discarded_at = t
                return False
            if policy == 1:      # every non-OK return carries its message
                self._warning(f"doStep at t = {t!r} accepted with the last valid outputs held: {self._eval_message}")
            elif self._segment_start is None:    # hold: one message where a segment begins
                again = " (the step was repeated after its discard)" if repeat else ""
                self._notice(f"t = {t!r}: infeasible from here, the outputs hold their last valid values and "
                             f"status = {int(self._val[self._status_vr])} until a feasible pose{again}: "
                             f"{self._eval_message}")
            if self._segment_start is None:
                self._segment_start, self._segment_steps = t, 0
            self._segment_steps += 1
            self._discarded_at = None
            self._last_start, self._last_pushed = t, False
            self._time = t + h
            self._dirty = self._dirty or bool(estimating)
            return True
        if self._segment_start is not None:
            n = self._segment_steps
            self._notice(f"t = {t!r}: feasible again after {n} held step{'' if n == 1 else 's'} from "
                         f"t = {self._segment_start!r}")
            self._segment_start, self._segment_steps = None, 0
        self._discarded_at = None
        deriv.push(self._history, t, tuple(self._val[0:6]))
        self._last_start, self._last_pushed = t, True
        self._time = t + h
        if estimating:
            self._dirty = True     # the estimates depend on the time and the history
        return True

    # ------------------------------------------------------------------ parameters

    def _build_params(self, context: str = "") -> bool:
        variant = self._val[self._variant_vr]
        if not (isinstance(variant, int) and 0 <= variant < len(spi.VARIANTS)):
            self._error(f"{context}invalid parameter variant = {variant!r}: must be one of "
                        + ", ".join(f"{v.code} ({v.name})" for v in spi.VARIANTS))
            return False
        policy = self._val[self._policy_vr]
        if not (isinstance(policy, int) and 0 <= policy < len(spi.POLICIES)):
            self._error(f"{context}invalid parameter infeasible_pose_policy = {policy!r}: must be one of "
                        + ", ".join(f"{i} ({n})" for i, (n, _) in enumerate(spi.POLICIES)))
            return False
        flat = {name: self._val[vr] for vr, name in self._param_names}
        try:
            self._params = sc.unflatten_params(flat, name="fmu")
        except sc.ParameterError as exc:
            self._error(f"{context}{exc} [parameter {exc.field}]")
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
        self._eval_ok = self._have_valid = True
        return True

    def _fail(self, flags: int, message: str) -> bool:
        """No valid outputs: they keep their last valid values (before any, the home solution),
        ``status`` says why; the getters return fmi2OK and doStep reports it per policy."""
        self._val[self._status_vr] = int(flags)
        self._eval_ok = False
        self._eval_message = message
        if not self._have_valid:
            self._hold_home_solution()
        return False

    def _hold_home_solution(self) -> None:
        """The static solution at the home pose (zero rates, no external wrench); a component that
        is not finite there holds 0.  Never NaN: a getter returns fmi2OK."""
        r = sc.inverse_dynamics(self._params, self._params.home_pose, (0.0,) * 6, (0.0,) * 6, (0.0,) * 3,
                                (0.0,) * 3, self._variant)
        self._val[self._out0:self._status_vr] = [x if math.isfinite(x) else 0.0 for x in spi.output_values(r)]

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

    # ------------------------------------------------------------------ FMU state (model part)

    def model_state(self) -> dict:
        # the immutable PlatformParams are rebuilt from the parameter values on restore
        return {"time": self._time, "history": [[t, list(q)] for t, q in self._history],
                "last_start": self._last_start if math.isfinite(self._last_start) else None,
                "last_pushed": self._last_pushed, "discarded_at": self._discarded_at,
                "segment_start": self._segment_start, "segment_steps": self._segment_steps,
                "have_valid": self._have_valid,
                "dirty": self._dirty, "eval_ok": self._eval_ok, "eval_message": self._eval_message}

    def model_checked_state(self, state: dict, fields: dict) -> dict:
        time = float(state["time"])
        history = [(float(t), tuple(float(c) for c in q)) for t, q in state["history"]]
        points = [*(t for t, _ in history), time]      # increasing, the current time last
        if (not math.isfinite(time) or len(history) > 3 or any(len(q) != 6 for _, q in history)
                or any(not (a < b) for a, b in zip(points, points[1:], strict=False))):
            raise ValueError("inconsistent time or derivative history")
        last = state["last_start"]
        segment_start = None if state["segment_start"] is None else float(state["segment_start"])
        segment_steps = state["segment_steps"]
        have_valid, eval_ok, dirty = bool(state["have_valid"]), bool(state["eval_ok"]), bool(state["dirty"])
        if (not isinstance(segment_steps, int) or segment_steps < 0 or (segment_start is None) != (segment_steps == 0)
                or (segment_start is not None and not math.isfinite(segment_start)) or (eval_ok and not have_valid)):
            raise ValueError("inconsistent held-segment fields")
        val = fields["val"]
        outputs = val[self._out0:self._status_vr]
        # outputs are returned as they are unless stale and never valid: never fmi2OK with NaN
        if (not dirty or have_valid) and not all(math.isfinite(x) for x in outputs):
            bad = next(i for i, x in enumerate(outputs) if not math.isfinite(x))
            raise ValueError(f"output {self._spec[self._out0 + bad].name} = {outputs[bad]!r} is not a finite number")
        all_flags = sum(f.bit for f in spi.STATUS_FLAGS)
        status = val[self._status_vr]
        if not (0 <= status <= all_flags and status & ~all_flags == 0) or (eval_ok and not dirty and status != 0):
            raise ValueError(f"status = {status!r} is not a valid combination of status flags for these outputs")
        out = {"time": time, "history": history,
               "last_start": -math.inf if last is None else float(last),
               "last_pushed": bool(state["last_pushed"]),
               "discarded_at": None if state["discarded_at"] is None else float(state["discarded_at"]),
               "dirty": dirty, "segment_start": segment_start, "segment_steps": segment_steps,
               "have_valid": have_valid, "eval_ok": eval_ok, "eval_message": str(state["eval_message"])}
        params = None
        if fields["mode"] in ("stepping", "terminated"):
            flat = {name: val[vr] for vr, name in self._param_names}
            try:
                params = sc.unflatten_params(flat, name="fmu")
            except sc.ParameterError as exc:
                raise ValueError(str(exc)) from None
            if not (0 <= val[self._variant_vr] < len(spi.VARIANTS)
                    and 0 <= val[self._policy_vr] < len(spi.POLICIES)):
                raise ValueError("invalid variant or infeasible_pose_policy")
        out["params"] = params
        return out

    def model_apply_state(self, fields: dict) -> None:
        self._time = fields["time"]
        self._history = list(fields["history"])
        self._last_start, self._last_pushed = fields["last_start"], fields["last_pushed"]
        self._discarded_at = fields["discarded_at"]
        self._segment_start, self._segment_steps = fields["segment_start"], fields["segment_steps"]
        self._have_valid = fields["have_valid"]
        self._dirty, self._eval_ok, self._eval_message = fields["dirty"], fields["eval_ok"], fields["eval_message"]
        self._params = fields["params"]
        if self._params is not None:
            self._variant = sc.Variant(spi.VARIANTS[self._val[self._variant_vr]].name)
