"""Hemisphere-plane impact of paper §4.1 (Fig. 8) against the analytic Eqs. 27-28.

Set-up (PHYSICS.md §5): the poly-superquadric hemisphere rx+ = ry± = rz± = r0 = 6 mm,
rx- = 0.01 mm, n1 = n2 = 2, rho = 2500 kg/m^3, Table 2 (E = 1e9 Pa, nu = 0.3, no friction, no
tangential damping), no gravity. Its symmetry axis d (local +x, toward the dome) is tilted
phi0 below the horizontal: A_geo = R_y(phi0); the geometric origin starts just above r0 and the
body falls at v = -1 m/s onto the plane z = 0.

Two damping variants:
* ``restitution`` (default): e = 0.85 given; the normal damping uses the effective mass of the
  contact point, so the contact point rebounds with e for every phi0 as Eqs. 27-28 assume.
* ``paper``: the paper's raw C_n = 0.04 with Table 1's m* = m. This gives e = 0.8746 in 1-D
  (clipped law), not 0.85, and the lever arm changes the effective damping with phi0
  (PHYSICS.md §5, §7): expect deviations of about 0.02 from the analytic table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from polysq_cli.engine.scene import MaterialSpec, Planes, Scene
from polysq_cli.engine.step import advance, prime
from polysq_cli.kernels.geom_wall import plane_contact
from polysq_cli.kernels.integrate import angular_velocity
from polysq_cli.shapes import Shape

R0 = 0.006
RHO = 2500.0
E_TABLE2 = 1e9
NU_TABLE2 = 0.3
RESTITUTION = 0.85
PAPER_CN = 0.04


def hemisphere() -> Shape:
    """The paper's §4.1 body: rx- = 0.01 mm."""
    return Shape.poly_superquadric(rx=(R0, 1e-5), ry=(R0, R0), rz=(R0, R0), n1=2, n2=2,
                                   name="hemisphere")


def analytic(phi0_deg: float, e: float = RESTITUTION) -> tuple[float, float]:
    """(r0 w+ / v-, v+ / v-) of Eqs. 27-28 for the ideal hemisphere (m = 2/3 pi rho r0^3,
    I_yy = 83/320 m r0^2, c0 = 3 r0 / 8), with v- = -1 m/s."""
    m = 2.0 / 3.0 * math.pi * RHO * R0**3
    iyy = 83.0 / 320.0 * m * R0**2
    lever = 3.0 * R0 / 8.0 * math.cos(math.radians(phi0_deg))
    v_minus = -1.0
    w_plus = -m * v_minus * (1.0 + e) * lever / (iyy + m * lever**2)
    v_plus = -w_plus * lever - e * v_minus
    return R0 * w_plus / v_minus, v_plus / v_minus


@dataclass
class ImpactResult:
    phi0_deg: float
    r0w_over_v: float
    vplus_over_v: float
    contact_duration_s: float
    steps: int
    history: np.ndarray  # columns: t (s), r0 w_y / v-, v_z / v-, overlap (m)


def simulate(phi0_deg: float, variant: str = "restitution", dt: float = 1e-6,
             newton_tol: float = 1e-12, record: bool = False) -> ImpactResult:
    """One impact; runs until the body has left the plane."""
    if variant == "restitution":
        mat = MaterialSpec(RHO, E_TABLE2, NU_TABLE2, 0.0, 0.0, 0.0, restitution=RESTITUTION)
    elif variant == "paper":
        mat = MaterialSpec(RHO, E_TABLE2, NU_TABLE2, 0.0, 0.0, 0.0, normal_damping=PAPER_CN)
    else:
        raise ValueError(f"variant = {variant!r}: choose 'restitution' or 'paper'")
    body = hemisphere()
    scene = Scene.build([body], [mat], 1, dt=dt, gravity=(0.0, 0.0, 0.0),
                        planes=Planes.of([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]))
    scene.newton_tol = newton_tol
    p = math.radians(phi0_deg)
    gap = 2.0 * dt  # one or two steps of free flight at 1 m/s before contact
    scene.place(0, (0.0, 0.0, R0 + gap), (math.cos(p / 2), 0.0, math.sin(p / 2), 0.0),
                vel=(0.0, 0.0, -1.0))
    prime(scene)
    part = scene.particles
    rows = []
    inv_inertia = np.empty((part.n, 6))  # angular_velocity's second output, not used here
    t_first = t_last = None
    steps = 0
    limit = int(round(2e-3 / dt))
    while steps < limit:
        stats = advance(scene, 1)
        steps += 1
        if stats.wall_contacts:
            t_first = scene.time if t_first is None else t_first
            t_last = scene.time
        if record:
            angular_velocity(part.quat, part.angmom, part.inertia, part.omega, inv_inertia)
            rows.append((scene.time, -R0 * part.omega[0, 1], -part.vel[0, 2], _overlap(scene)))
        if t_first is not None and not stats.wall_contacts:
            break
    angular_velocity(part.quat, part.angmom, part.inertia, part.omega, inv_inertia)
    return ImpactResult(phi0_deg, -R0 * part.omega[0, 1], -part.vel[0, 2],
                        (t_last - t_first + dt) if t_first is not None else 0.0, steps,
                        np.array(rows).reshape(-1, 4))


def _overlap(scene: Scene) -> float:
    """Current overlap of the body with the plane z = 0 (m)."""
    o = scene.origin[0]
    R = tuple(scene.rot[0])
    sh = scene.shapes
    ov, *_ = plane_contact(tuple(o), R, tuple(sh.semi_axes[0]), sh.blockiness[0, 0],
                           sh.blockiness[0, 1], False, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    return max(ov, 0.0)


def table(angles, variant: str = "restitution", dt: float = 1e-6):
    """Rows of (phi0, r0w/v, analytic, v+/v, analytic, contact duration) per angle."""
    out = []
    for phi in angles:
        r = simulate(float(phi), variant, dt)
        a_w, a_v = analytic(float(phi))
        out.append((float(phi), r.r0w_over_v, a_w, r.vplus_over_v, a_v, r.contact_duration_s))
    return out
