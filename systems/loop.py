"""The closed loop, defined once: its four components, the connections (name to name) and the
parameter values.  :mod:`systems.ssp` and :mod:`systems.osp` write it out, :mod:`systems.engines`
runs the files, and ``stewart system run`` changes some values of a file (trajectory, gains).

    source (StewartPoseSource) --pose, pose_dot, pose_ddot--> inverse (StewartPlatform)
    inverse --actuator_force--> controller.feedforward_force
    inverse --leg_length, leg_rate--> controller.leg_length_ref, leg_rate_ref
    plant (StewartPlatformPlant) --leg_length, leg_rate--> controller.leg_length, leg_rate
    controller --actuator_force--> plant.actuator_force

Gains and step (docs/system.md, "Gains"): a fixed-step co-simulation master (libcosim's and Ecos'
fixed-step algorithms) hands every output to its inputs at the next communication point, so each
connection is one step h of delay: the plant feels a feedforward force computed for the commanded
pose 2 steps earlier, and the controller's feedback acts on a measurement 1 to 2 steps old.  The
tracking error with feedforward is then about (pose rate) x (2.5 h), proportional to h: h = 0.5 ms
keeps the 1 Hz six-axis sine within 0.02 deg and 0.15 mm (1 ms would give 0.04 deg, too close to the
0.05 deg bound).  The leg-space PD gains set the feedback's bandwidth against the platform's
leg-space mass (14 to 162 kg for the reference platform, the eigenvalues of M J^-1 at home):
kp = 5e4 N/m and kd = 4e3 N s/m put the heaviest mode at 2.8 Hz with damping ratio 0.7 (the
lightest, 9.5 Hz, over-damped), far below the delay's limit (kd h / m = 0.14 < 1 for the lightest
mode) -- so the loop is stable with the delay, and feedback alone, which needs an error to make any
force (the weight, 170 N per leg, sags the legs by 3.4 mm), is more than 10 times worse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import stewart_core as sc
from stewart_core.vocabulary import POSE_AXES

#: communication step of the shipped system [s] (see the module docstring)
STEP_S = 5e-4
#: leg-space PD gains of the shipped system [N/m], [N s/m]
KP = 5.0e4
KD = 4.0e3
#: the inverse FMU's infeasible_pose_policy: 2 = hold (every call fmi2OK, the status output tells;
#: libcosim ends an execution at an fmi2Discard)
INVERSE_POLICY = 2

#: instance name -> FMU model identifier (the FMU file is <identifier>.fmu)
COMPONENTS: dict[str, str] = {
    "source": "StewartPoseSource",
    "inverse": "StewartPlatform",
    "controller": "StewartController",
    "plant": "StewartPlatformPlant",
}
#: instance name -> the name fmu.models.build_model_fmu builds it by (None: the inverse FMU, fmu.build)
BUILD_NAMES: dict[str, str | None] = {"source": "pose_source", "inverse": None, "controller": "controller",
                                      "plant": "plant"}
#: the pose source's codes of its Integer ``trajectory`` parameter (fmu/pose_source_interface.py KINDS);
#: csv plays the table in the FMU's resources (fmu.models.pose_source_with_trajectory)
TRAJECTORY_CODES = {"p2p": 0, "sine": 1, "csv": 2}

LEGS = tuple(range(1, sc.N_LEGS + 1))


def _pose(prefix: str) -> list[str]:
    return [f"{prefix}.{k}" for k in POSE_AXES]


def _legs(prefix: str) -> list[str]:
    return [f"{prefix}[{i}]" for i in LEGS]


@dataclass(frozen=True)
class Connection:
    start: str                  #: instance of the output
    output: str                 #: its variable
    end: str                    #: instance of the input
    input: str                  #: its variable


def connections() -> tuple[Connection, ...]:
    """The loop's 54 Real connections, in the order of the module docstring."""
    out = [Connection("source", n, "inverse", n) for g in ("pose", "pose_dot", "pose_ddot") for n in _pose(g)]
    for src, dst in (("actuator_force", "feedforward_force"), ("leg_length", "leg_length_ref"),
                     ("leg_rate", "leg_rate_ref")):
        out += [Connection("inverse", a, "controller", b) for a, b in zip(_legs(src), _legs(dst), strict=True)]
    for name in ("leg_length", "leg_rate"):
        out += [Connection("plant", n, "controller", n) for n in _legs(name)]
    out += [Connection("controller", n, "plant", n) for n in _legs("actuator_force")]
    return tuple(out)


def connectors(instance: str) -> list[tuple[str, str]]:
    """(variable, "input" | "output") of every connected variable of ``instance``, in connection order."""
    seen: dict[str, str] = {}
    for c in connections():
        if c.start == instance:
            seen.setdefault(c.output, "output")
        if c.end == instance:
            seen.setdefault(c.input, "input")
    return list(seen.items())


#: a parameter value: float -> Real, int -> Integer (bool is not used)
Value = float | int


def trajectory_parameters(trajectory) -> dict[str, Value]:
    """The pose source's parameters for a ``pipelines.trajectories`` P2P, Sine or CSV trajectory (a CSV
    trajectory's table is not a parameter: it goes into the FMU's resources, :func:`csv_source_fmu`)."""
    kind = trajectory.kind
    if kind not in TRAJECTORY_CODES:
        raise ValueError(f"the pose-source FMU runs p2p, sine and csv trajectories, not {kind!r}")
    values: dict[str, Value] = {"trajectory": TRAJECTORY_CODES[kind]}
    if kind == "csv":
        return values
    if kind == "p2p":
        groups = {"p2p.start": trajectory.start, "p2p.end": trajectory.end}
        values.update({"p2p.move": trajectory.move, "p2p.accel_fraction": trajectory.accel_fraction,
                       "p2p.hold": trajectory.hold})
    else:
        groups = {"sine.center": trajectory.center, "sine.amplitude": trajectory.amplitude,
                  "sine.frequency": trajectory.frequency, "sine.phase": trajectory.phase}
    for prefix, vec in groups.items():
        values.update({n: float(v) for n, v in zip(_pose(prefix), vec, strict=True)})
    return {k: (float(v) if isinstance(v, float | np.floating) else v) for k, v in values.items()}


def initial_state(trajectory) -> dict[str, float]:
    """The plant's initial_pose and initial_pose_dot: the trajectory's at t = 0 (the plant starts on it)."""
    pose, dot, _ = trajectory.sample(np.array([0.0]))
    return {**{n: float(v) for n, v in zip(_pose("initial_pose"), pose[0], strict=True)},
            **{n: float(v) for n, v in zip(_pose("initial_pose_dot"), dot[0], strict=True)}}


def gains(kp: float = KP, kd: float = KD, feedforward_gain: float = 1.0) -> dict[str, float]:
    return {"kp": float(kp), "kd": float(kd), "feedforward_gain": float(feedforward_gain)}


@dataclass(frozen=True)
class Loop:
    """The loop's parameter values (instance -> name -> value), its step and stop time."""
    parameters: dict[str, dict[str, Value]]
    step_s: float
    stop_s: float

    @property
    def platform(self) -> sc.PlatformParams:
        return platform_from_values(self.parameters["plant"])


def platform_values(params: sc.PlatformParams) -> dict[str, float]:
    """Every platform parameter under its FMU name (the inverse's and the plant's)."""
    return {k: float(v) for k, v in sc.flatten_params(params).items()}


def platform_from_values(values: dict[str, Value]) -> sc.PlatformParams:
    """The platform of a component's parameter values (the FMU's defaults, the reference platform, where
    absent); named after the built-in platform it equals, else ``system``."""
    flat = sc.flatten_params(sc.builtin_params("reference"))
    flat.update({k: float(v) for k, v in values.items() if k in flat})
    for name in sc.BUILTIN_PLATFORMS:
        builtin = sc.builtin_params(name)
        if platform_values(builtin) == flat:
            return builtin
    return sc.unflatten_params(flat, name="system")


def make_loop(platform: sc.PlatformParams | None = None, trajectory: str = "p2p", options: dict | None = None,
              kp: float = KP, kd: float = KD, feedforward_gain: float = 1.0, step_s: float = STEP_S,
              stop_s: float | None = None) -> Loop:
    """The loop for a platform, a trajectory spec (``p2p`` or ``sine`` with ``pipelines.trajectories``
    options) and gains; the stop time defaults to the trajectory's duration."""
    from pipelines.trajectories import make_trajectory

    platform = platform or sc.builtin_params("reference")
    traj = make_trajectory(trajectory, np.asarray(platform.home_pose, dtype=float), options or {})
    flat = platform_values(platform)
    params = {
        "source": trajectory_parameters(traj),
        "inverse": {**flat, "infeasible_pose_policy": INVERSE_POLICY},
        "controller": gains(kp, kd, feedforward_gain),
        "plant": {**flat, **initial_state(traj), "max_substep": float(step_s)},
    }
    return Loop(params, float(step_s), float(stop_s if stop_s is not None else traj.duration_s))


def trajectory_overrides(platform: sc.PlatformParams, trajectory: str, options: dict | None = None):
    """(source parameters, plant initial state, natural duration [s]) for another trajectory in a given loop."""
    from pipelines.trajectories import make_trajectory

    traj = make_trajectory(trajectory, np.asarray(platform.home_pose, dtype=float), options or {})
    return trajectory_parameters(traj), initial_state(traj), float(traj.duration_s)


def csv_source_fmu(trajectory, base_fmu, dest):
    """A copy of the pose-source FMU ``base_fmu`` at ``dest`` that plays a ``pipelines.trajectories``
    CSV trajectory (its table in the FMU's resources; the same binaries)."""
    from fmu.models import pose_source_with_trajectory

    return pose_source_with_trajectory(trajectory.path, dest, spline=trajectory.spline, angles=trajectory.angles,
                                       fmu=base_fmu)
