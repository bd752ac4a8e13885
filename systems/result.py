"""The result of a system run (/work/notes/system_contract.md): every signal of the loop at every
communication point, from t0, as the engine recorded it, plus what the run was.

Tracking errors compare the plant's pose with the commanded pose at the same communication point:
the position error is the distance between the platform origins [m], the angle error the largest
absolute difference of roll, pitch or yaw [rad]."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import stewart_core as sc
from stewart_core.vocabulary import MASS_MATRIX_FLAG, STATUS_FLAGS

#: the per-point arrays: name -> columns (1: shape (n,), 6: shape (n, 6))
ARRAYS = {"time_s": 1, "pose_ref": 6, "pose_ref_dot": 6, "pose_plant": 6, "pose_plant_dot": 6,
          "leg_length_ref": 6, "leg_length_plant": 6, "force_feedforward": 6, "force_feedback": 6,
          "force_total": 6, "status_inverse": 1, "status_plant": 1}


@dataclass(frozen=True)
class SystemResult:
    time_s: np.ndarray              #: (n,) communication points [s], t0 first
    pose_ref: np.ndarray            #: (n, 6) commanded pose (the pose source's output) [m, rad]
    pose_ref_dot: np.ndarray        #: (n, 6) its rate [m/s, rad/s]
    pose_plant: np.ndarray          #: (n, 6) the plant's pose [m, rad]
    pose_plant_dot: np.ndarray      #: (n, 6) its rate [m/s, rad/s]
    leg_length_ref: np.ndarray      #: (n, 6) the inverse FMU's leg lengths (the controller's reference) [m]
    leg_length_plant: np.ndarray    #: (n, 6) the plant's leg lengths [m]
    force_feedforward: np.ndarray   #: (n, 6) the feedforward part of the applied force (feedforward_gain x inverse) [N]
    force_feedback: np.ndarray      #: (n, 6) the controller's PD force [N]
    force_total: np.ndarray         #: (n, 6) the controller's actuator force, the plant's input [N]
    status_inverse: np.ndarray      #: (n,) int, the inverse FMU's status flags
    status_plant: np.ndarray        #: (n,) int, the plant's status flags
    engine: str                     #: "libcosim" | "ecos"
    step_s: float
    system_file: str                #: the system file run (relative to the working directory where possible)
    platform: sc.PlatformParams     #: the plant's platform parameters
    fmu_paths: dict[str, str]       #: instance -> FMU file name
    #: instance -> name -> value of the parameters the run set (the file's, with the run's changes)
    parameters: dict = field(default_factory=dict)
    #: the engine's own words when it ended the run early ("" when it reached the stop time)
    message: str = ""

    @property
    def n(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def position_error_m(self) -> np.ndarray:
        """(n,) distance between the commanded and the plant's platform origin [m]."""
        return np.linalg.norm(self.pose_plant[:, :3] - self.pose_ref[:, :3], axis=1)

    @property
    def angle_error_rad(self) -> np.ndarray:
        """(n,) largest |difference| of roll, pitch, yaw between the plant and the command [rad]."""
        return np.max(np.abs(self.pose_plant[:, 3:] - self.pose_ref[:, 3:]), axis=1)

    def max_position_error_mm(self) -> float:
        return float(np.max(self.position_error_m)) * 1e3

    def max_angle_error_deg(self) -> float:
        return math.degrees(float(np.max(self.angle_error_rad)))

    def status_segments(self) -> list[dict]:
        """Where the run left the valid workspace: one entry per run of equal non-zero status of the
        inverse FMU (the commanded pose) or of the plant, with its time range, the flags and, for a
        stroke limit, the legs outside the stroke (at the commanded pose for the inverse, whose
        outputs hold their last valid values; measured for the plant)."""
        out = []
        for component, status in (("inverse", self.status_inverse), ("plant", self.status_plant)):
            status = np.asarray(status, dtype=np.int64)
            # runs of equal status: their first points, then keep the non-zero ones
            starts = np.flatnonzero(np.r_[True, status[1:] != status[:-1]])
            ends = np.r_[starts[1:] - 1, self.n - 1]
            for i, j in zip(starts, ends, strict=True):
                if status[i] == 0:
                    continue
                out.append({"component": component, "start_s": float(self.time_s[i]), "end_s": float(self.time_s[j]),
                            "points": int(j - i + 1), "status": int(status[i]), "flags": flag_texts(int(status[i])),
                            "legs_outside_stroke": self._legs_outside(component, int(i), int(j))})
        return sorted(out, key=lambda s: (s["start_s"], s["component"]))

    def _legs_outside(self, component: str, i: int, j: int) -> list[int]:
        lo, hi = self.platform.stroke_min_m, self.platform.stroke_max_m
        if component == "plant":
            lengths = self.leg_length_plant[i:j + 1]
        else:
            poses = self.pose_ref[i:j + 1]
            zeros = np.zeros_like(poses)
            lengths = sc.inverse_dynamics_batch(self.platform, poses, zeros, zeros).leg_length_m
        bad = np.any((lengths < lo) | (lengths > hi), axis=0)
        return [int(k) + 1 for k in np.flatnonzero(bad)]

    def tracking(self) -> dict:
        """The figures ``stewart system run`` prints and summary.json holds."""
        return {"max_position_error_mm": self.max_position_error_mm(),
                "max_angle_error_deg": self.max_angle_error_deg(),
                "rms_position_error_mm": float(np.sqrt(np.mean(self.position_error_m ** 2))) * 1e3,
                "rms_angle_error_deg": math.degrees(float(np.sqrt(np.mean(self.angle_error_rad ** 2))))}


def flag_texts(status: int) -> list[str]:
    """The texts of the flags set in a status (the inverse's flags and the plant's mass-matrix flag)."""
    return [f.text for f in (*STATUS_FLAGS, MASS_MATRIX_FLAG) if status & f.bit]
