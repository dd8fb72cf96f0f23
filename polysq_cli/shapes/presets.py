"""Named shapes of the paper (§4.1, §5, §5.2, §5.3 and Fig. 17).

A preset is a base superquadric (semi-axes a:b:c and blockiness n1, n2) plus a ratio r+ : r- per
axis. How a ratio splits a base semi-axis is not stated in the paper; we take the reading that
makes "half", "quarter" and "eighth" bodies what their names say: **the larger of each pair equals
the base semi-axis** and the other is base / ratio (ratio >= 1) or base * ratio (ratio < 1). For the
pebble (ratios 0.7, 0.4, 0.5 on a 1:1:1 base) this is the reading of PHYSICS.md §2 (all r- equal).
Without ``d_eq`` a preset has its largest base semi-axis equal to 1 m; ``d_eq`` rescales it exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

from polysq_cli.shapes.shape import Shape, ShapeError


@dataclass(frozen=True)
class Preset:
    description: str
    base: tuple[float, float, float]
    n1: float
    n2: float
    ratios: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def shape(self, name: str) -> Shape:
        top = max(self.base)
        axes = []
        for base, ratio in zip(self.base, self.ratios):
            base = base / top
            axes += [base, base / ratio] if ratio >= 1.0 else [base * ratio, base]
        return Shape(*axes, n1=self.n1, n2=self.n2, name=name)


_SPHERE = (1.0, 1.0, 1.0)
_ELLIPSOID = (3.0, 4.0, 5.0)

PRESETS: dict[str, Preset] = {
    "sphere": Preset("sphere (n1 = n2 = 2)", _SPHERE, 2, 2),
    "ellipsoid": Preset("ellipsoid a:b:c = 3:4:5 (paper §5.3)", _ELLIPSOID, 2, 2),
    "cylinder": Preset("cylinder-like superquadric, axis z (n1 = 6, n2 = 2)", _SPHERE, 6, 2),
    "cube": Preset("cube-like superquadric (n1 = n2 = 6, paper §5)", _SPHERE, 6, 6),
    "pebble": Preset("pebble poly-superquadric, r+:r- = 0.7, 0.4, 0.5 (paper §5)",
                     _SPHERE, 2, 2, (0.7, 0.4, 0.5)),
    "hemisphere": Preset("hemisphere of the impact test, rx- = r0/600 (0.01 mm at r0 = 6 mm, "
                         "paper §4.1)", _SPHERE, 2, 2, (600.0, 1.0, 1.0)),
    "half_sphere": Preset("approximate half sphere, rx+:rx- = 3.5 (paper Fig. 17b)",
                          _SPHERE, 2, 2, (3.5, 1.0, 1.0)),
    "quarter_sphere": Preset("approximate quarter sphere, rx, ry ratios 3.5 (Fig. 17c)",
                             _SPHERE, 2, 2, (3.5, 3.5, 1.0)),
    "eighth_sphere": Preset("approximate eighth sphere, all ratios 3.5 (Fig. 17d)",
                            _SPHERE, 2, 2, (3.5, 3.5, 3.5)),
    "half_cylinder": Preset("approximate half cylinder, rx+:rx- = 3.5 (Fig. 17b)",
                            _SPHERE, 6, 2, (3.5, 1.0, 1.0)),
    "quarter_cylinder": Preset("approximate quarter cylinder, rx, ry ratios 3.5 (Fig. 17c)",
                               _SPHERE, 6, 2, (3.5, 3.5, 1.0)),
    "eighth_cylinder": Preset("approximate eighth cylinder, all ratios 3.5 (Fig. 17d)",
                              _SPHERE, 6, 2, (3.5, 3.5, 3.5)),
    "half_ellipsoid": Preset("approximate half ellipsoid 3:4:5, rx+:rx- = 1.5 (Fig. 17b)",
                             _ELLIPSOID, 2, 2, (1.5, 1.0, 1.0)),
    "quarter_ellipsoid": Preset("approximate quarter ellipsoid 3:4:5, ratios 1.5, 2 (Fig. 17c)",
                                _ELLIPSOID, 2, 2, (1.5, 2.0, 1.0)),
    "eighth_ellipsoid": Preset("approximate eighth ellipsoid 3:4:5, ratios 1.5, 2, 2.5 "
                               "(Fig. 17d)", _ELLIPSOID, 2, 2, (1.5, 2.0, 2.5)),
}

PRESET_NAMES = tuple(PRESETS)


def make_preset(name: str, d_eq: float | None = None, n1: float | None = None,
                n2: float | None = None, blockiness: float | None = None) -> Shape:
    """Build preset ``name``; ``blockiness`` sets n1 = n2 and excludes ``n1``/``n2``."""
    if name not in PRESETS:
        raise ShapeError(f"preset = {name!r}: unknown; choose one of {', '.join(PRESET_NAMES)}")
    if blockiness is not None and (n1 is not None or n2 is not None):
        raise ShapeError("give either blockiness (sets n1 = n2) or n1/n2, not both")
    if blockiness is not None:
        n1 = n2 = blockiness
    shape = PRESETS[name].shape(name)
    if n1 is not None or n2 is not None:
        shape = shape.with_blockiness(n1, n2)
    if d_eq is not None:
        shape = shape.with_d_eq(d_eq)
    return shape
