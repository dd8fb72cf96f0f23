"""Quantities derived from a validated case: species shapes, materials, time step.

Plain Python; the scene builder and ``polysq validate`` both use these, so what a user sees in the
summary is what the solver gets.
"""

from __future__ import annotations

import math

from polysq_cli.config.schema import Case, Material, ShapeSpec, Species
from polysq_cli.shapes import Shape
from polysq_cli.shapes.presets import make_preset


def spec_shape(spec: ShapeSpec, d_eq: float | None) -> Shape:
    """The shape a spec describes, scaled exactly to volume-equivalent diameter ``d_eq`` (m).

    With ``d_eq`` None explicit semi-axes are taken in metres and presets keep their unit size.
    """
    if spec.preset is not None:
        return make_preset(spec.preset, d_eq=d_eq, n1=spec.n1, n2=spec.n2,
                           blockiness=spec.blockiness)
    n1 = spec.blockiness if spec.blockiness is not None else (spec.n1 or 2.0)
    n2 = spec.blockiness if spec.blockiness is not None else (spec.n2 or 2.0)
    if spec.semi_axes is not None:
        a, b, c = spec.semi_axes
        axes = (a, a, b, b, c, c)
    else:
        axes = (*spec.rx, *spec.ry, *spec.rz)
    if d_eq is not None:
        # Proportions: normalise first so that extreme magnitudes scale without overflow.
        top = max(axes)
        axes = tuple(r / top for r in axes)
    shape = Shape(*axes, n1=n1, n2=n2)
    return shape if d_eq is None else shape.with_d_eq(d_eq)


def species_shape(species: Species) -> Shape:
    shape = spec_shape(species.shape, species.d_eq)
    return Shape(*shape.semi_axes, n1=shape.n1, n2=shape.n2, name=species.name)


def default_material_name(case: Case) -> str | None:
    """The material used where none is named: the only one, else None (then naming is required)."""
    return next(iter(case.materials)) if len(case.materials) == 1 else None


def species_material_name(case: Case, species: Species) -> str | None:
    return species.material if species.material is not None else default_material_name(case)


def wall_material_name(case: Case) -> str | None:
    wall = case.geometry.wall_material
    return wall if wall is not None else default_material_name(case)


def rayleigh_time_step(material: Material, radius: float) -> float:
    """Rayleigh time step pi R sqrt(rho/G) / (0.1631 nu + 0.8766), G = E / (2 (1 + nu)) (PHYSICS §6)."""
    nu = material.poisson_ratio
    shear = material.youngs_modulus / (2.0 * (1.0 + nu))
    return math.pi * radius * math.sqrt(material.density / shear) / (0.1631 * nu + 0.8766)


def case_rayleigh_time_step(case: Case) -> float:
    """Smallest Rayleigh step over the species, with R the volume-equivalent radius."""
    steps = []
    for sp in case.species:
        name = species_material_name(case, sp)
        steps.append(rayleigh_time_step(case.materials[name], 0.5 * sp.d_eq))
    return min(steps)


def resolved_time_step(case: Case) -> float:
    ts = case.time_step
    return ts.dt if ts.dt is not None else ts.rayleigh_fraction * case_rayleigh_time_step(case)


# Time steps per Hertz contact that resolve it (the pre-run check asks for them, the guard's
# contact-resolution stop advises them).
RESOLVED_CONTACT_STEPS = 20


def contact_duration(m_eff: float, r_eff: float, e_star: float, speed: float) -> float:
    """Hertz contact duration t_c = 2.8683 (m*^2 / (R* E*^2 v))^(1/5) (PHYSICS.md §6)."""
    return 2.8683 * (m_eff**2 / (r_eff * e_star**2 * speed)) ** 0.2


def case_contact_duration(case: Case) -> float:
    """Shortest particle-particle Hertz contact over the species, at the speed of a fall from
    the container height (the fastest impacts of packing)."""
    speed = max(math.sqrt(2.0 * 9.81 * case.geometry.container.height), 0.1)
    shortest = math.inf
    for sp in case.species:
        mat = case.materials[species_material_name(case, sp)]
        e_star = mat.youngs_modulus / (2.0 * (1.0 - mat.poisson_ratio**2))
        mass = mat.density * math.pi * sp.d_eq**3 / 6.0
        shortest = min(shortest, contact_duration(0.5 * mass, 0.25 * sp.d_eq, e_star, speed))
    return shortest
