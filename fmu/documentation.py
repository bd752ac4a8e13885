"""``documentation/index.html`` of the FMU: interface, conventions, behaviour, host requirements.

Generated from the interface table at build time, so it lists exactly the FMU's variables.
"""

from __future__ import annotations

import html

from . import stewart_platform_interface as spi
from .fmi3_interface import start_text, variables3

_HOSTS = {
    "native": ("<p>The binaries are plain C (no Python, no other runtime): linux64 (needs glibc &ge; 2.17 "
               "when built with zig, libc and libm only), win64 and darwin64 (x86_64) when the build had zig. "
               "<code>sources/</code> holds the complete C99 source (listed in &lt;SourceFiles&gt;): compile "
               "every <code>.c</code> file with <code>-I sources</code> and link with libm. No environment "
               "variables, no resources: the FMU may be unzipped anywhere. "
               "<code>fmi2GetDirectionalDerivative</code> gives the exact derivatives of the Real outputs "
               "w.r.t. the Real inputs (forward mode in the C kernel; 0 while the outputs are held).</p>"),
    "pythonfmu": ("<p>This is the <b>pythonfmu build</b>: it embeds CPython. A C/C++ host process needs "
                  "<code>libpython3.11.so</code> loaded before the FMU (e.g. <code>LD_PRELOAD</code>), "
                  "<code>PYTHONHOME</code> set to that Python's prefix and numpy importable "
                  "(<code>PYTHONPATH</code>). linux64 only. All instances in a process share one Python "
                  "interpreter and its modules. Prefer the native build (the default of "
                  "<code>python -m fmu.build</code>).</p>"),
}


def index_html(kind: str) -> bytes:
    rows = []
    for vr, v in enumerate(spi.variables()):
        start = "" if v.start is None else (str(v.start).lower() if isinstance(v.start, bool) else f"{v.start!r}")
        rng = "" if v.min is None and v.max is None else f"[{'' if v.min is None else v.min!r}, " \
                                                          f"{'' if v.max is None else v.max!r}]"
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in (
            vr, v.name, v.causality, v.type, v.unit or "", start, rng, v.description)) + "</tr>")
    policies = "".join(f"<li><code>{i}</code> {n}: {html.escape(t)}</li>" for i, (n, t) in enumerate(spi.POLICIES))
    flags = "".join(f"<li><code>{f.bit}</code> {html.escape(f.text)}</li>" for f in spi.STATUS_FLAGS)
    variants = "".join(f"<li><code>{v.code}</code> {v.name}: {html.escape(v.description)}</li>" for v in spi.VARIANTS)
    text = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{spi.MODEL_IDENTIFIER} FMU</title></head>
<body>
<h1>{spi.MODEL_IDENTIFIER}: inverse dynamics of a 6-UPS Stewart platform (FMI 2.0 Co-Simulation)</h1>
<p>Newton-Euler inverse dynamics (Pedrammehr &amp; Mahboubkhah): for a prescribed platform pose, its first
and second time derivatives and an external wrench, the FMU gives the six actuator forces, the leg
lengths, rates and accelerations, the spherical-joint forces and universal-joint reaction moments.</p>
<h2>Conventions</h2>
<ul>
<li>SI units throughout (m, rad, s, kg, N, N&middot;m); angles are shown in degrees (displayUnit).</li>
<li>pose = (x, y, z, roll, pitch, yaw): platform origin in the world frame, R = Rz(yaw) Ry(pitch) Rx(roll);
pose_dot, pose_ddot: time derivatives of those six numbers (Euler-angle rates, not angular velocity).</li>
<li>f_ext, m_ext: external force and moment on the platform at its origin, in the platform frame.
Leg vectors (joint forces, U-joint moments) are in the world frame. Leg i = 1..6.</li>
</ul>
<h2>Behaviour</h2>
<ul>
<li>Algebraic model, direct feedthrough: after fmi2SetReal of inputs, fmi2GetReal returns the outputs of
those inputs (evaluated lazily); outputs are valid already in initialization mode (initial unknowns).</li>
<li>fmi2DoStep advances time; any positive step size; a step repeated from the last accepted communication
point is accepted (the derivative history is rolled back), so a master may retry a step another FMU
discarded.</li>
<li>An evaluation without valid outputs (NaN/inf input, leg outside the stroke, near-singular or
ill-conditioned pose, non-finite result) keeps the last valid outputs, sets <code>status</code> and is
reported according to <code>infeasible_pose_policy</code>:<ul>{policies}</ul>
fmi2GetBooleanStatus(fmi2Terminated) is always false: a discarded step never ends the simulation.</li>
<li><code>status</code> flags (bitwise OR):<ul>{flags}</ul></li>
<li><code>variant</code> (Integer):<ul>{variants}</ul></li>
<li><code>estimate_derivatives = true</code>: pose_dot and pose_ddot are estimated from the pose at the current
and the last two accepted communication points (variable-step backward differences of the quadratic
through the three points); the pose_dot/pose_ddot inputs are then ignored.</li>
<li>Invalid parameters: fmi2Error from fmi2ExitInitializationMode with a message naming the parameter and its
value. Illegal calls: fmi2Error with a message naming the call and the instance state.</li>
<li>FMU state: get/set/serialize/deserialize; serialized states are versioned, size- and checksum-checked
and carry the GUID; a corrupted or foreign state is rejected with fmi2Error and the instance unchanged.</li>
</ul>
<h2>Host requirements</h2>
{_HOSTS[kind]}
<h2>Variables</h2>
<table border="1" cellspacing="0" cellpadding="2">
<tr><th>vr</th><th>name</th><th>causality</th><th>type</th><th>unit</th><th>start</th><th>[min, max]</th>
<th>description</th></tr>
{chr(10).join(rows)}
</table>
</body></html>
"""
    return text.encode()


def index_html3() -> bytes:
    """documentation/index.html: the FMI 3.0 variables; the behaviour is the FMI 2.0 FMU's."""
    rows = []
    for v in variables3():
        dims = "".join(f"[{d}]" for d in v.dims)
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in (
            v.value_reference, v.name + dims, v.causality, v.variability, v.type, v.unit or "",
            start_text(v) or "", v.description)) + "</tr>")
    text = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{spi.MODEL_IDENTIFIER} FMU (FMI 3.0)</title></head>
<body>
<h1>{spi.MODEL_IDENTIFIER}: inverse dynamics of a 6-UPS Stewart platform (FMI 3.0 Co-Simulation)</h1>
<p>The same model as the FMI 2.0 FMU, with the inputs and per-leg outputs as arrays (element order
row-major: <code>joint_force[i][k]</code> is leg i+1, component x, y, z). Outputs are bit-identical to the
FMI 2.0 FMU's on the same inputs. Co-Simulation only; no event mode, clocks or intermediate update.
<code>fmi3DoStep</code> reports an infeasible pose per <code>infeasible_pose_policy</code> (0 discard: fmi3Discard,
nothing changes, <code>lastSuccessfulTime</code> stays at the communication point; 1 warning; 2 hold, the
default); the getters return fmi3OK with the last valid outputs and <code>status</code> tells why.
Tunable parameters, FMU states with serialization, <code>fmi3GetDirectionalDerivative</code> and
<code>fmi3GetAdjointDerivative</code> (the kernel's exact Jacobian). Plain C binaries (libc and libm only),
<code>sources/buildDescription.xml</code> for a source build; no environment variables, no resources.</p>
<table border="1" cellspacing="0" cellpadding="2">
<tr><th>vr</th><th>name</th><th>causality</th><th>variability</th><th>type</th><th>unit</th><th>start</th>
<th>description</th></tr>
{chr(10).join(rows)}
</table>
</body></html>
"""
    return text.encode()
