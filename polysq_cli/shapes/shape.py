"""The one shape type: a poly-superquadric of eight one-eighth superquadrics (paper §2.2).

A shape holds the six semi-axes rx+, rx-, ry+, ry-, rz+, rz- (m) and the blockiness n1, n2 shared by
all octants. A plain superquadric, ellipsoid or sphere is the same type with symmetric or equal
axes; ``shape_class`` names the cheapest exact contact algorithm for it (the demotion ladder of
DESIGN.md §4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from polysq_cli.kernels.constants import ELLIPSOID, POLYSQ, SHAPE_CLASS_NAMES, SPHERE, SQ
from polysq_cli.shapes import mass as _mass

N_MIN = 2.0
"""Blockiness below 2 makes |x|^n non-smooth on the axes (infinite curvature): not supported."""


class ShapeError(ValueError):
    """An invalid shape parameter; the message names the parameter and what is allowed."""


def _pnorm(u: float, v: float, n: float) -> float:
    """Largest distance from the centre on the super-ellipse |x/u|^n + |y/v|^n = 1 (PHYSICS §4)."""
    if n <= 2.0:
        return max(u, v)
    m = 2.0 * n / (n - 2.0)
    big = max(u, v)
    return big * ((u / big) ** m + (v / big) ** m) ** (1.0 / m)


@dataclass(frozen=True)
class Shape:
    """A poly-superquadric: semi-axes (m) and blockiness; immutable and hashable.

    Use the constructors ``Shape.poly_superquadric``, ``Shape.superquadric``, ``Shape.preset``.

    >>> Shape.superquadric(0.002, 0.002, 0.002) == Shape(*[0.002] * 6, n1=2, n2=2)
    True
    """

    rx_plus: float
    rx_minus: float
    ry_plus: float
    ry_minus: float
    rz_plus: float
    rz_minus: float
    n1: float
    n2: float
    name: str = "custom"

    def __post_init__(self):
        for field in ("rx_plus", "rx_minus", "ry_plus", "ry_minus", "rz_plus", "rz_minus"):
            r = getattr(self, field)
            if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0.0):
                raise ShapeError(f"{field} = {r!r}: semi-axes must be finite and > 0 (metres)")
            object.__setattr__(self, field, float(r))
        for field in ("n1", "n2"):
            n = getattr(self, field)
            if not (isinstance(n, (int, float)) and math.isfinite(n) and n >= N_MIN):
                raise ShapeError(f"{field} = {n!r}: blockiness must be a finite number >= 2")
            object.__setattr__(self, field, float(n))

    # -- constructors -------------------------------------------------------------------------
    @classmethod
    def poly_superquadric(cls, rx, ry, rz, n1: float = 2.0, n2: float = 2.0,
                          name: str = "custom") -> "Shape":
        """From (plus, minus) semi-axis pairs along x, y and z (m).

        >>> pebble = Shape.poly_superquadric(rx=(0.7, 1.0), ry=(0.4, 1.0), rz=(0.5, 1.0))
        >>> pebble.shape_class_name, pebble.rx, (pebble.n1, pebble.n2)
        ('polysq', (0.7, 1.0), (2.0, 2.0))
        """
        pairs = []
        for axis, pair in (("rx", rx), ("ry", ry), ("rz", rz)):
            try:
                plus, minus = pair
            except (TypeError, ValueError):
                raise ShapeError(f"{axis} = {pair!r}: give a pair (plus, minus)") from None
            pairs += [plus, minus]
        return cls(*pairs, n1=n1, n2=n2, name=name)

    @classmethod
    def superquadric(cls, a: float, b: float, c: float, n1: float = 2.0, n2: float = 2.0,
                     name: str = "custom") -> "Shape":
        """A symmetric superquadric with semi-axes a, b, c (m).

        >>> Shape.superquadric(0.002, 0.002, 0.002, n1=6, n2=6).shape_class_name
        'sq'
        """
        return cls(a, a, b, b, c, c, n1=n1, n2=n2, name=name)

    @classmethod
    def preset(cls, name: str, d_eq: float | None = None, *, n1: float | None = None,
               n2: float | None = None, blockiness: float | None = None) -> "Shape":
        """A named shape of the paper (see ``shapes.presets.PRESETS``), optionally rescaled to the
        volume-equivalent diameter ``d_eq`` (m) and with its blockiness overridden.

        >>> cube = Shape.preset("cube", d_eq=0.005)
        >>> cube.name, round(float(cube.d_eq), 12), cube.n1, cube.n2
        ('cube', 0.005, 6.0, 6.0)
        >>> Shape.preset("pebble", blockiness=4).n2
        4.0
        """
        from polysq_cli.shapes.presets import make_preset

        return make_preset(name, d_eq=d_eq, n1=n1, n2=n2, blockiness=blockiness)

    # -- derived quantities -------------------------------------------------------------------
    @property
    def semi_axes(self) -> np.ndarray:
        """(6,) rx+, rx-, ry+, ry-, rz+, rz- in m.

        >>> Shape.superquadric(1, 2, 3).semi_axes.tolist()
        [1.0, 1.0, 2.0, 2.0, 3.0, 3.0]
        """
        return np.array([self.rx_plus, self.rx_minus, self.ry_plus, self.ry_minus,
                         self.rz_plus, self.rz_minus])

    @property
    def rx(self) -> tuple[float, float]:
        """(rx+, rx-) in m.

        >>> half = Shape.preset("half_sphere")
        >>> half.rx, half.ry
        ((1.0, 0.2857142857142857), (1.0, 1.0))
        """
        return (self.rx_plus, self.rx_minus)

    @property
    def ry(self) -> tuple[float, float]:
        """(ry+, ry-) in m.

        >>> Shape.preset("quarter_sphere").ry
        (1.0, 0.2857142857142857)
        """
        return (self.ry_plus, self.ry_minus)

    @property
    def rz(self) -> tuple[float, float]:
        """(rz+, rz-) in m.

        >>> Shape.preset("pebble").rz
        (0.5, 1.0)
        """
        return (self.rz_plus, self.rz_minus)

    @property
    def volume(self) -> float:
        """Exact volume, m^3.

        >>> import math
        >>> math.isclose(Shape.superquadric(1, 1, 1).volume, 4 / 3 * math.pi, rel_tol=1e-14)
        True
        """
        return _mass.raw_moments(self.semi_axes, self.n1, self.n2)[0]

    @property
    def d_eq(self) -> float:
        """Volume-equivalent diameter (6 V / pi)^(1/3), m.

        >>> round(float(Shape.superquadric(0.001, 0.001, 0.001).d_eq), 12)
        0.002
        """
        return (6.0 * self.volume / math.pi) ** (1.0 / 3.0)

    @property
    def bounding_radius(self) -> float:
        """Exact radius of the smallest sphere about the geometric origin containing the body.

        >>> Shape.superquadric(1, 2, 3).bounding_radius
        3.0
        >>> round(Shape.superquadric(1, 1, 1, n1=6, n2=6).bounding_radius, 6)  # cube corner
        1.44225
        """
        a = max(self.rx_plus, self.rx_minus)
        b = max(self.ry_plus, self.ry_minus)
        c = max(self.rz_plus, self.rz_minus)
        return _pnorm(_pnorm(a, b, self.n2), c, self.n1)

    @property
    def shape_class(self) -> int:
        """Cheapest exact class (kernels.constants): SPHERE < ELLIPSOID < SQ < POLYSQ.

        Comparisons are exact on purpose: a demoted shape must be the same body, not a close one.

        >>> [s.shape_class_name for s in (Shape.superquadric(1, 1, 1), Shape.superquadric(1, 2, 3),
        ...                               Shape.superquadric(1, 2, 3, n1=4),
        ...                               Shape.poly_superquadric((1, 0.5), (1, 1), (1, 1)))]
        ['sphere', 'ellipsoid', 'sq', 'polysq']
        """
        if self.rx_plus != self.rx_minus or self.ry_plus != self.ry_minus \
                or self.rz_plus != self.rz_minus:
            return POLYSQ
        if self.n1 != 2.0 or self.n2 != 2.0:
            return SQ
        if self.rx_plus == self.ry_plus == self.rz_plus:
            return SPHERE
        return ELLIPSOID

    @property
    def shape_class_name(self) -> str:
        """The name of ``shape_class``: "sphere", "ellipsoid", "sq" or "polysq".

        >>> Shape.preset("pebble").shape_class_name
        'polysq'
        """
        return SHAPE_CLASS_NAMES[self.shape_class]

    # -- transformations ----------------------------------------------------------------------
    def scaled(self, factor: float) -> "Shape":
        """Every semi-axis multiplied by ``factor`` (> 0).

        >>> Shape.superquadric(1, 2, 3).scaled(0.001).semi_axes.tolist()
        [0.001, 0.001, 0.002, 0.002, 0.003, 0.003]
        """
        if not (math.isfinite(factor) and factor > 0.0):
            raise ShapeError(f"scale factor = {factor!r}: must be finite and > 0")
        return Shape(*(float(r) * factor for r in self.semi_axes), n1=self.n1, n2=self.n2,
                     name=self.name)

    def with_d_eq(self, d_eq: float) -> "Shape":
        """Rescaled so that the volume-equivalent diameter is ``d_eq`` (m), PHYSICS.md §2.

        >>> round(float(Shape.preset("pebble").with_d_eq(0.005).d_eq), 12)
        0.005
        """
        if not (isinstance(d_eq, (int, float)) and math.isfinite(d_eq) and d_eq > 0.0):
            raise ShapeError(f"d_eq = {d_eq!r}: must be finite and > 0 (metres)")
        return self.scaled((math.pi * d_eq**3 / (6.0 * self.volume)) ** (1.0 / 3.0))

    def with_blockiness(self, n1: float | None = None, n2: float | None = None) -> "Shape":
        """Same semi-axes, blockiness replaced where given.

        >>> cylinder = Shape.preset("sphere").with_blockiness(n1=6)
        >>> cylinder.n1, cylinder.n2, cylinder.shape_class_name
        (6.0, 2.0, 'sq')
        """
        return Shape(*self.semi_axes, n1=self.n1 if n1 is None else n1,
                     n2=self.n2 if n2 is None else n2, name=self.name)

    def mass_properties(self, density: float) -> _mass.MassProperties:
        """Exact mass properties at ``density`` (kg/m^3); see ``shapes.mass.MassProperties``.

        >>> import math
        >>> p = Shape.preset("sphere", d_eq=0.005).mass_properties(2500.0)
        >>> math.isclose(p.mass, 2500.0 * math.pi * 0.005**3 / 6, rel_tol=1e-14)
        True
        """
        if not (math.isfinite(density) and density > 0.0):
            raise ShapeError(f"density = {density!r}: must be finite and > 0 (kg/m^3)")
        return _mass.exact_mass_properties(self.semi_axes, self.n1, self.n2, density,
                                           self.bounding_radius)

    def grid_mass_properties(self, density: float, refine: float = 1.0) -> _mass.MassProperties:
        """The paper's background-grid estimate; ``refine`` divides the paper's cell edge.

        >>> sphere = Shape.preset("sphere", d_eq=0.005)
        >>> grid = sphere.grid_mass_properties(2500.0, refine=2)
        >>> bool(abs(grid.mass / sphere.mass_properties(2500.0).mass - 1) < 0.01)
        True
        """
        return _mass.grid_mass_properties(self.semi_axes, self.n1, self.n2, density,
                                          self.bounding_radius, refine=refine)
