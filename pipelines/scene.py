"""Geometry for visualisation, vectorised over a batch of poses (shared by both sinks).

Frames (the same names in MCAP and rerun):

* ``world`` -- fixed, z up (stewart_core's world frame {W});
* ``base`` -- fixed, coincides with ``world`` (the base plate and the U joints b_i);
* ``platform`` -- at the pose: origin X, rotation R = Rz(yaw) Ry(pitch) Rx(roll) (frame {P});
* ``leg<i>`` (i = 1..6) -- at the U joint b_i, child of ``base``: z along the leg n_i (towards the
  platform), y along the U joint's moving axis v_i = n_i x u_i / |n_i x u_i|, x = y x z, so the
  frame turns with the universal joint.  The cylinder (lower part) is drawn in it;
* ``leg<i>_rod`` -- child of ``leg<i>`` at the S joint, translated by the leg length along z: the
  piston (upper part) is drawn in it, so it slides out of the cylinder as the leg extends.

Legs are drawn as telescoping actuators whose two parts overlap at every length.  The drawing
lengths are not in the platform file (its inertial data do not give them: a part's
``com_distance`` says where its mass is, not how long it is); they follow from the stroke
[l_min, l_max] by two documented defaults (:data:`CYLINDER_FRACTION`, :data:`OVERLAP_FRACTION`):

* cylinder, from the U joint along n_i: L_c = 0.9 l_min, so it never reaches the S joint;
* rod (piston), from the S joint back along -n_i: L_r = l_max - L_c + 0.1 l_min, so at the
  longest leg of the stroke it still reaches 0.1 l_min into the cylinder.

Inside the stroke both parts keep these lengths (the overlap L_c + L_r - l is between 0.1 l_min
and l_max - l_min + 0.1 l_min).  Beyond it (a commanded pose the FMU flags or discards) the parts
adapt so that they still overlap and stay between the joints -- cylinder min(L_c, 0.9 l), rod
min(max(L_r, l - cylinder + 0.1 l_min), l) -- and the leg is marked: its rod is drawn in
:data:`OUT_OF_STROKE_RGBA` instead of the rod grey.  Radii: sqrt(2 I_nn / m) of each part's
inertia (the axial inertia of a solid cylinder is m r^2 / 2), clipped to [5, 100] mm, the rod at
most 0.8 of the cylinder so it shows as the thinner part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import stewart_core as sc

N_LEGS = 6
#: Drawn cylinder length / stroke.min_length (see the module docstring).
CYLINDER_FRACTION = 0.9
#: Overlap of rod and cylinder at stroke.max_length, as a fraction of stroke.min_length.
OVERLAP_FRACTION = 0.1
#: Colour of a rod whose leg is outside the stroke (RGBA, 0-255): magenta, not on the force map.
OUT_OF_STROKE_RGBA = (230, 0, 200, 255)
#: Colour of a rod inside the stroke (RGBA, 0-255): polished-steel grey.
ROD_RGBA = (205, 205, 210, 255)
#: Opacity (0-255) of a cylinder at a step without valid outputs (record.valid_steps): the FMU held
#: its last valid forces, so the colour is not this pose's force -- drawn faint, the commanded
#: pose still drawn where it was asked to go.
HELD_ALPHA = 60


def rotation_matrices(rpy: np.ndarray) -> np.ndarray:
    """(n, 3, 3) R = Rz(yaw) Ry(pitch) Rx(roll) for (n, 3) roll, pitch, yaw [rad]."""
    comps = sc.kinematics.rotation_components(rpy[:, 0], rpy[:, 1], rpy[:, 2], sin=np.sin, cos=np.cos)
    return np.stack(comps, axis=-1).reshape(-1, 3, 3)


def quaternions(R: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w) of (..., 3, 3) rotation matrices (Shepperd's method:
    branch on the largest diagonal term so no division by a small number)."""
    m = R.reshape(-1, 3, 3)
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    q = np.empty((m.shape[0], 4))
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], tr], axis=1)
    case = np.argmax(diag, axis=1)
    for c in range(4):
        sel = case == c
        if not np.any(sel):
            continue
        s = m[sel]
        if c == 3:
            r = np.sqrt(1.0 + tr[sel]) * 2.0
            q[sel] = np.stack([(s[:, 2, 1] - s[:, 1, 2]) / r, (s[:, 0, 2] - s[:, 2, 0]) / r,
                               (s[:, 1, 0] - s[:, 0, 1]) / r, 0.25 * r], axis=1)
        else:
            i, j, k = c, (c + 1) % 3, (c + 2) % 3
            r = np.sqrt(1.0 + s[:, i, i] - s[:, j, j] - s[:, k, k]) * 2.0
            out = np.empty((s.shape[0], 4))
            out[:, i] = 0.25 * r
            out[:, j] = (s[:, j, i] + s[:, i, j]) / r
            out[:, k] = (s[:, k, i] + s[:, i, k]) / r
            out[:, 3] = (s[:, k, j] - s[:, j, k]) / r
            q[sel] = out
    q *= np.where(q[:, 3:4] < 0.0, -1.0, 1.0)     # w >= 0: one representative per rotation
    return q.reshape(*R.shape[:-2], 4)


@dataclass(frozen=True)
class PartSize:
    """Drawn size of one leg part [m]."""

    length: float
    radius: float


@dataclass(frozen=True)
class PlatformDrawing:
    """Constant drawing data of a platform: joint positions and part sizes [m]."""

    base_joints: np.ndarray       # (6, 3) b_i, world
    platform_joints: np.ndarray   # (6, 3) p_i, platform frame
    base_axes: np.ndarray         # (6, 3) u_i, world
    cylinders: tuple[PartSize, ...]   # lengths as drawn inside the stroke
    rods: tuple[PartSize, ...]
    base_radius: float
    platform_radius: float
    stroke: tuple[float, float]

    @staticmethod
    def of(params: sc.PlatformParams) -> PlatformDrawing:
        def radius(part: sc.LegPart) -> float:
            return min(max(float(np.sqrt(2.0 * part.inertia_kg_m2[0, 0] / part.mass_kg)), 0.005), 0.1)

        lmin, lmax = params.stroke_min_m, params.stroke_max_m
        cyl_len = CYLINDER_FRACTION * lmin
        rod_len = lmax - cyl_len + OVERLAP_FRACTION * lmin
        cyl = tuple(PartSize(cyl_len, radius(p)) for p in params.lower)
        rods = tuple(PartSize(rod_len, min(radius(p), 0.8 * c.radius)) for p, c in zip(params.upper, cyl, strict=True))
        return PlatformDrawing(
            np.array(params.base_joints_m), np.array(params.platform_joints_m), np.array(params.base_axes), cyl, rods,
            float(np.linalg.norm(params.base_joints_m[:, :2], axis=1).max()) * 1.1,
            float(np.linalg.norm(params.platform_joints_m[:, :2], axis=1).max()) * 1.1,
            (lmin, lmax))

    def part_lengths(self, length: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Drawn (cylinder, rod) lengths [m] and the out-of-stroke mark (bool) for leg lengths
        ``length`` [m] of shape (..., 6) (see the module docstring)."""
        lmin, lmax = self.stroke
        cyl_nominal = np.array([c.length for c in self.cylinders])
        rod_nominal = np.array([r.length for r in self.rods])
        cyl = np.minimum(cyl_nominal, CYLINDER_FRACTION * length)
        rod = np.minimum(np.maximum(rod_nominal, length - cyl + OVERLAP_FRACTION * lmin), length)
        out = (length < lmin) | (length > lmax)
        return cyl, rod, out


@dataclass(frozen=True)
class SceneBatch:
    """Visual state of n poses.  All in the world frame unless noted."""

    platform_translation: np.ndarray  # (n, 3) [m]
    platform_quaternion: np.ndarray   # (n, 4) x, y, z, w
    platform_joints: np.ndarray       # (n, 6, 3) S-joint centres a_i [m]
    leg_unit: np.ndarray              # (n, 6, 3) n_i
    leg_length: np.ndarray            # (n, 6) |a_i - b_i| [m] (of the commanded pose)
    leg_quaternion: np.ndarray        # (n, 6, 4) orientation of frame leg<i> in base
    ujoint_sin: np.ndarray            # (n, 6) |n_i x u_i| (-> 0 at the U-joint singularity)
    cylinder_length: np.ndarray       # (n, 6) drawn cylinder length from b_i [m]
    rod_length: np.ndarray            # (n, 6) drawn rod length from a_i [m]
    out_of_stroke: np.ndarray         # (n, 6) bool: leg length outside the stroke (drawing marks it)


def scene_batch(drawing: PlatformDrawing, pose: np.ndarray) -> SceneBatch:
    """Frames and leg geometry of (n, 6) poses [m, rad] (the commanded pose, so a discarded step
    still shows where the platform was asked to go)."""
    R = rotation_matrices(pose[:, 3:6])
    a = pose[:, None, :3] + np.einsum("nij,kj->nki", R, drawing.platform_joints)
    leg = a - drawing.base_joints[None]
    length = np.linalg.norm(leg, axis=2)
    n = leg / np.maximum(length, 1e-12)[..., None]
    v = np.cross(n, drawing.base_axes[None])
    s = np.linalg.norm(v, axis=2)
    # Near the U-joint singularity v is undefined: fall back to any axis perpendicular to n so the
    # drawing stays finite (the FMU flags the step).
    fallback = np.cross(n, np.where(np.abs(n[..., 2:3]) < 0.9, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]))
    v = np.where((s > 1e-9)[..., None], v, fallback)
    v /= np.linalg.norm(v, axis=2, keepdims=True)
    x = np.cross(v, n)
    frame = np.stack([x, v, n], axis=-1)          # columns are the leg frame's axes in world
    cyl, rod, out = drawing.part_lengths(length)
    return SceneBatch(pose[:, :3].copy(), quaternions(R), a, n, length, quaternions(frame), s, cyl, rod, out)


def force_colors(force: np.ndarray, scale: float) -> np.ndarray:
    """(..., 4) RGBA uint8 colours of actuator forces [N] on a diverging map: blue = pulling
    (negative), grey = 0, red = pushing (positive), saturated at |force| = ``scale``."""
    x = np.clip(np.asarray(force, dtype=float) / max(scale, 1e-9), -1.0, 1.0)
    w = np.abs(x)[..., None]
    # grey + w (end - grey), with the end chosen per value (one product, not one per end)
    rgb = _GREY + w * np.where((x >= 0.0)[..., None], _RED - _GREY, _BLUE - _GREY)
    out = np.empty((*x.shape, 4), dtype=np.uint8)
    out[..., :3] = np.rint(rgb, out=rgb)
    out[..., 3] = 255
    return out


def part_colors(force: np.ndarray, scale: float, valid: np.ndarray, out_of_stroke: np.ndarray) -> np.ndarray:
    """(n, 12, 4) RGBA uint8 colours of each step's leg parts, cylinders 1..6 then rods 1..6: a
    cylinder by its actuator force ``force`` (n, 6) [N] (:func:`force_colors`), faint
    (:data:`HELD_ALPHA`) where the step is not ``valid`` (held outputs); a rod steel grey, magenta
    where its leg is ``out_of_stroke`` (n, 6).  Both logs draw these colours."""
    cyl = force_colors(force, scale)
    cyl[~np.asarray(valid, dtype=bool), :, 3] = HELD_ALPHA
    rod = np.where(np.asarray(out_of_stroke, dtype=bool)[..., None], np.array(OUT_OF_STROKE_RGBA, np.uint8),
                   np.array(ROD_RGBA, np.uint8)).astype(np.uint8)
    return np.concatenate([cyl, rod], axis=-2)


#: The ends and the middle of the force colour map (RGB, 0-255).
_GREY, _RED, _BLUE = np.array([190.0, 190.0, 190.0]), np.array([220.0, 40.0, 30.0]), np.array([40.0, 90.0, 220.0])


#: Most trajectory samples the colour-scale pre-pass evaluates (evenly spaced over the run).
SCALE_SAMPLES = 2000


@dataclass(frozen=True)
class RunScales:
    """Scales of a run's drawing, taken from the run before it starts (:func:`run_scales`).

    force_N: colour saturation force S [N] (map -S blue .. 0 grey .. +S red); plot_ranges: for
    each plot (``actuator_force``, ``leg_length``, ``leg_rate``) the (lo, hi) the six legs span."""

    force_N: float
    plot_ranges: dict


def run_scales(params: sc.PlatformParams, inputs: np.ndarray, variant: str = "full") -> RunScales:
    """Scales taken from the run: stewart_core's inverse dynamics at ``inputs`` ((n, 24) rows of
    the record's inputs -- the runner passes up to :data:`SCALE_SAMPLES` steps spread evenly over
    the run).  S is the largest |actuator force| rounded up to two significant digits (a force
    between samples beyond S saturates); no finite sample: :func:`home_force_scale`."""
    try:
        res = sc.inverse_dynamics_batch(params, inputs[:, 0:6], inputs[:, 6:12], inputs[:, 12:18],
                                        f_ext=inputs[:, 18:21], m_ext=inputs[:, 21:24], variant=variant)
    except (sc.InputError, sc.KernelLoadError, ValueError):
        return RunScales(home_force_scale(params), {})
    ranges = {}
    for key, values in (("actuator_force", res.actuator_force_N), ("leg_length", res.leg_length_m),
                        ("leg_rate", res.leg_rate_m_s)):
        finite = np.asarray(values)[np.isfinite(values)]
        if finite.size:
            ranges[key] = (float(finite.min()), float(finite.max()))
    peak = max(abs(ranges["actuator_force"][0]), abs(ranges["actuator_force"][1])) if "actuator_force" in ranges \
        else 0.0
    if not peak > 0.0:
        return RunScales(home_force_scale(params), ranges)
    unit = 10.0 ** (np.floor(np.log10(peak)) - 1)
    return RunScales(float(np.ceil(peak / unit - 1e-9) * unit), ranges)


def home_force_scale(params: sc.PlatformParams) -> float:
    """Fallback saturation force [N]: three times the largest static actuator force at home."""
    res = sc.inverse_dynamics(params, params.home_pose, np.zeros(6), np.zeros(6))
    static = float(np.nanmax(np.abs(res.actuator_force_N)))
    return 3.0 * static if np.isfinite(static) and static > 0.0 else 1000.0
