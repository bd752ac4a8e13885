"""A URDF of a Stewart platform, generated from its parameters (``stewart export urdf [-p PLATFORM]``).

URDF describes a tree, and a 6-UPS platform is six closed loops; the tree here cuts each loop at
its S joint, and every frame a viewer needs is a link named like the frames of the MCAP's /tf:

* ``base`` (the root; the base plate) and ``platform`` (the top plate), reached from ``base`` by six
  virtual joints carrying the pose: prismatic ``platform_x``, ``platform_y``, ``platform_z`` [m],
  then revolute ``platform_yaw``, ``platform_pitch``, ``platform_roll`` [rad] -- R = Rz(yaw)
  Ry(pitch) Rx(roll), so the joint values are the pose's six numbers;
* per leg n = 1..6 the U joint as two revolute joints, ``leg<n>_u1`` about the base axis u_i (to
  the massless cross link ``leg<n>_cross``) and ``leg<n>_u2`` about the moving axis v_i, to the
  link ``leg<n>`` -- the lower part (cylinder), its frame at b_i with z along the leg and y along v_i,
  as /tf's ``leg<n>``; then the prismatic ``leg<n>_piston`` (the leg length, along z) to
  ``leg<n>_rod`` -- the upper part (piston), its frame at the S joint, as /tf's ``leg<n>_rod``;
* the joints' own places as fixed frames: ``u<n>`` on the base at b_i, ``s<n>`` on the platform at
  p_i (where each piston tip meets the platform).

Visuals are the drawing of pipelines/scene.py (the same part lengths and radii); inertials are the
platform file's masses, centres of mass and inertias.  :func:`joint_values` gives the joint values
of commanded poses, so the URDF's links take the /tf frames at every step.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

import stewart_core as sc

from .scene import N_LEGS, PlatformDrawing, scene_batch

#: Name of the URDF among a run.mcap's attachments (also published on /robot_description).
ROBOT_DESCRIPTION_ATTACHMENT = "platform.urdf"
#: The pose's virtual joints, base -> platform, in chain order: (name, type, axis).
POSE_JOINTS = (("platform_x", "prismatic", (1, 0, 0)), ("platform_y", "prismatic", (0, 1, 0)),
               ("platform_z", "prismatic", (0, 0, 1)), ("platform_yaw", "revolute", (0, 0, 1)),
               ("platform_pitch", "revolute", (0, 1, 0)), ("platform_roll", "revolute", (1, 0, 0)))
#: Columns of the pose (x, y, z, roll, pitch, yaw) that drive POSE_JOINTS, in their order.
_POSE_COLUMNS = (0, 1, 2, 5, 4, 3)


def _cross_frames(params: sc.PlatformParams) -> np.ndarray:
    """(6, 3, 3) rotation of each leg's U-joint cross at zero angles (columns x, y, z in the base):
    x along the base axis u_i, z the home leg direction made perpendicular to u_i, y = z x x, so
    both U-joint angles are 0 at home."""
    home = scene_batch(PlatformDrawing.of(params), np.asarray(params.home_pose, float)[None])
    out = np.empty((N_LEGS, 3, 3))
    for i in range(N_LEGS):
        u = np.asarray(params.base_axes[i], float)
        u = u / np.linalg.norm(u)
        n = home.leg_unit[0, i]
        z = n - (n @ u) * u
        z /= np.linalg.norm(z)
        out[i] = np.stack([u, np.cross(z, u), z], axis=1)
    return out


def joint_values(params: sc.PlatformParams, pose: np.ndarray) -> dict[str, np.ndarray]:
    """Joint name -> (n,) values [m or rad] putting the URDF's links at the /tf frames of (n, 6)
    commanded poses: the pose joints, each leg's two U-joint angles and its piston length."""
    pose = np.atleast_2d(np.asarray(pose, float))
    scene = scene_batch(PlatformDrawing.of(params), pose)
    values = {name: pose[:, col] for (name, _, _), col in zip(POSE_JOINTS, _POSE_COLUMNS, strict=True)}
    cross = _cross_frames(params)
    for i in range(N_LEGS):
        # the leg frame L = C0 Rx(a1) Ry(a2): C0^T v = (0, cos a1, sin a1), and u (C0's x) has
        # no y component in L: L^T u = (cos a2, 0, sin a2)
        frame = _matrices(scene.leg_quaternion[:, i])            # (n, 3, 3) columns x, v, n
        v_c = np.einsum("ji,nj->ni", cross[i], frame[:, :, 1])
        u = cross[i][:, 0]
        u_l = np.einsum("nji,j->ni", frame, u)
        values[f"leg{i + 1}_u1"] = np.arctan2(v_c[:, 2], v_c[:, 1])
        values[f"leg{i + 1}_u2"] = np.arctan2(u_l[:, 2], u_l[:, 0])
        values[f"leg{i + 1}_piston"] = scene.leg_length[:, i]
    return values


def _matrices(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 4) unit quaternions (x, y, z, w)."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF's fixed-axis roll, pitch, yaw of a rotation matrix (R = Rz(y) Ry(p) Rx(r))."""
    pitch = float(np.arcsin(-np.clip(R[2, 0], -1.0, 1.0)))
    return float(np.arctan2(R[2, 1], R[2, 2])), pitch, float(np.arctan2(R[1, 0], R[0, 0]))


def _num(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _inertial(mass: float, com: tuple[float, float, float], inertia: np.ndarray) -> str:
    i = inertia
    ixx, ixy, ixz, iyy, iyz, izz = (repr(float(v)) for v in (i[0, 0], i[0, 1], i[0, 2], i[1, 1], i[1, 2], i[2, 2]))
    return (f'<inertial><origin xyz="{_num(com)}" rpy="0 0 0"/><mass value="{float(mass)!r}"/>'
            f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial>')


def _cylinder(z_center: float, length: float, radius: float, material: str) -> str:
    return (f'<visual><origin xyz="0 0 {float(z_center)!r}" rpy="0 0 0"/><geometry><cylinder '
            f'radius="{float(radius)!r}" length="{float(length)!r}"/></geometry><material name="{material}"/></visual>')


def _link(name: str, body: str = "") -> str:
    return f"  <link name={quoteattr(name)}>{body}</link>"


def _joint(name: str, kind: str, parent: str, child: str, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None,
           limits: tuple[float, float] | None = None) -> str:
    out = (f"  <joint name={quoteattr(name)} type=\"{kind}\"><parent link={quoteattr(parent)}/>"
           f"<child link={quoteattr(child)}/><origin xyz=\"{_num(xyz)}\" rpy=\"{_num(rpy)}\"/>")
    if axis is not None:
        out += f'<axis xyz="{_num(axis)}"/>'
    if limits is not None:
        out += f'<limit lower="{float(limits[0])!r}" upper="{float(limits[1])!r}" effort="0" velocity="0"/>'
    return out + "</joint>"


def urdf(params: sc.PlatformParams) -> str:
    """The URDF (XML text) of ``params``: see the module docstring for its links and joints."""
    d = PlatformDrawing.of(params)
    cross = _cross_frames(params)
    big = 1e3                                  # the virtual pose joints: no limit worth the name
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr('stewart_' + params.name)}>",
             '  <material name="base"><color rgba="0.55 0.57 0.6 1"/></material>',
             '  <material name="platform"><color rgba="0.35 0.55 0.8 0.9"/></material>',
             '  <material name="cylinder"><color rgba="0.75 0.75 0.75 1"/></material>',
             '  <material name="rod"><color rgba="0.8 0.8 0.82 1"/></material>',
             _link("base", _cylinder(-0.015, 0.03, d.base_radius, "base"))]
    parent = "base"
    for (name, kind, axis), child in zip(POSE_JOINTS, ("platform_x_link", "platform_y_link", "platform_z_link",
                                                       "platform_yaw_link", "platform_pitch_link", "platform"),
                                         strict=True):
        limits = (-big, big) if kind == "prismatic" else (-np.pi, np.pi)
        lines.append(_joint(name, kind, parent, child, axis=axis, limits=limits))
        if child != "platform":
            lines.append(_link(child))
        parent = child
    lines.append(_link("platform", _cylinder(0.0, 0.03, d.platform_radius, "platform") + _inertial(
        params.platform_mass_kg, tuple(params.platform_com_m), np.asarray(params.platform_inertia_kg_m2))))
    for i in range(N_LEGS):
        n = i + 1
        lower, upper = params.lower[i], params.upper[i]
        # the part inertias are about (leg axis, ., .): the leg axis is the links' z
        perm = np.array([[0, 0, 1], [0, 1, 0], [1, 0, 0]])
        lines.append(_joint(f"leg{n}_u1", "revolute", "base", f"leg{n}_cross", xyz=params.base_joints_m[i],
                            rpy=_rpy(cross[i]), axis=(1, 0, 0), limits=(-np.pi, np.pi)))
        lines.append(_link(f"leg{n}_cross"))
        lines.append(_joint(f"leg{n}_u2", "revolute", f"leg{n}_cross", f"leg{n}", axis=(0, 1, 0),
                            limits=(-np.pi, np.pi)))
        cyl = d.cylinders[i]
        lines.append(_link(f"leg{n}", _cylinder(cyl.length / 2, cyl.length, cyl.radius, "cylinder") + _inertial(
            lower.mass_kg, (0.0, 0.0, lower.com_distance_m), perm @ np.asarray(lower.inertia_kg_m2) @ perm)))
        lines.append(_joint(f"leg{n}_piston", "prismatic", f"leg{n}", f"leg{n}_rod", axis=(0, 0, 1),
                            limits=(params.stroke_min_m, params.stroke_max_m)))
        rod = d.rods[i]
        lines.append(_link(f"leg{n}_rod", _cylinder(-rod.length / 2, rod.length, rod.radius, "rod") + _inertial(
            upper.mass_kg, (0.0, 0.0, -upper.com_distance_m), perm @ np.asarray(upper.inertia_kg_m2) @ perm)))
        lines.append(_joint(f"u{n}_frame", "fixed", "base", f"u{n}", xyz=params.base_joints_m[i]))
        lines.append(_link(f"u{n}"))
        lines.append(_joint(f"s{n}_frame", "fixed", "platform", f"s{n}", xyz=params.platform_joints_m[i]))
        lines.append(_link(f"s{n}"))
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
