"""Pictures of the shape presets for docs/shapes.md, drawn from the real shapes.

Each preset is tessellated with the simulator's own mesher (polysq_cli.report.tessellate, the
mesh that `polysq render` and `polysq export` draw) at its d_eq = 5 mm size and drawn in the
oblique view, each of its eight octants (one-eighth superquadrics) in its own colour, so the
pieces of a poly-superquadric show; the arrows give the directions of the shape axes x, y, z (the
+ side of each semi-axis pair). One extra picture shows how the blockiness n1, n2 change a
superquadric.

    .venv/bin/python docs/examples/render_presets.py             # writes docs/img/*.png
    .venv/bin/python docs/examples/render_presets.py --out DIR   # somewhere else
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from polysq_cli.api import PRESET_NAMES, Shape
from polysq_cli.report.tessellate import shape_mesh

D_EQ = 0.005  # m, the paper's particle size
RESOLUTION = 8  # mesh cells per octant edge
# One colour per octant, indexed by (x < 0) + 2 (y < 0) + 4 (z < 0): +z octants light, -z darker.
OCTANT_COLOURS = np.array([
    [0.99, 0.75, 0.44], [0.65, 0.81, 0.89], [0.70, 0.87, 0.54], [0.98, 0.60, 0.60],
    [0.89, 0.55, 0.20], [0.31, 0.55, 0.75], [0.40, 0.68, 0.30], [0.80, 0.33, 0.35],
])
AMBIENT = 0.35
AZIMUTH_DEG, ELEVATION_DEG = -115.0, 25.0


def camera() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(towards the viewer, screen right, screen up) unit vectors in the shape frame."""
    az, el = math.radians(AZIMUTH_DEG), math.radians(ELEVATION_DEG)
    towards = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.cross([0.0, 0.0, 1.0], towards)
    right /= np.linalg.norm(right)
    return towards, right, np.cross(towards, right)


def draw_shape(ax, shape: Shape, centre=(0.0, 0.0), resolution: int = RESOLUTION) -> None:
    """Draw ``shape`` (m) on ``ax`` in mm, its geometric origin at ``centre`` (screen mm)."""
    towards, right, up = camera()
    mesh = shape_mesh(shape.semi_axes, shape.n1, shape.n2, resolution)
    v, tri = mesh.vertices, mesh.triangles
    p0, p1, p2 = (v[tri[:, k]] for k in range(3))
    front = np.einsum("ij,j->i", np.cross(p1 - p0, p2 - p0), towards) > 0.0
    tri = tri[front]
    mid = v[tri].mean(axis=1)
    octant = (mid[:, 0] < 0) + 2 * (mid[:, 1] < 0) + 4 * (mid[:, 2] < 0)
    normal = mesh.normals[tri].sum(axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    light = towards + 0.6 * up - 0.4 * right
    light /= np.linalg.norm(light)
    shade = AMBIENT + (1.0 - AMBIENT) * np.clip(normal @ light, 0.0, 1.0)
    colour = OCTANT_COLOURS[octant] * shade[:, None]
    order = np.argsort(mid @ towards, kind="stable")  # painter's algorithm: far first
    screen = np.stack([v @ right, v @ up], axis=-1) * 1e3 + np.asarray(centre)
    polys = screen[tri[order]]
    ax.add_collection(PolyCollection(polys, facecolors=colour[order],
                                     edgecolors=colour[order], linewidths=0.3))


def draw_axes(ax, origin, length: float) -> None:
    """Arrows along the shape axes x, y, z, seen from the camera, at ``origin`` (screen mm)."""
    _, right, up = camera()
    for k, label in enumerate("xyz"):
        e = np.eye(3)[k]
        dx, dy = length * (e @ right), length * (e @ up)
        ax.annotate("", xy=(origin[0] + dx, origin[1] + dy), xytext=origin,
                    arrowprops=dict(arrowstyle="->", lw=0.8, color="0.25"))
        ax.text(origin[0] + 1.3 * dx, origin[1] + 1.3 * dy, label, fontsize=8, color="0.25",
                ha="center", va="center")


def _figure(width_in: float, height_in: float):
    fig = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    # No software/date metadata: the same shapes give the same bytes.
    fig.savefig(path, format="png", metadata={"Software": None})
    return path


def extent(shape: Shape) -> float:
    """Largest screen distance (mm) of the shape's surface from its geometric origin."""
    _, right, up = camera()
    v = shape_mesh(shape.semi_axes, shape.n1, shape.n2, RESOLUTION).vertices
    return float(np.abs(np.stack([v @ right, v @ up], axis=-1)).max() * 1e3)


def render_preset(name: str, out: Path, reach: float) -> Path:
    """One preset at d_eq = 5 mm, drawn to the common scale ``reach`` (mm from the origin to
    the frame), so that the pictures compare sizes."""
    shape = Shape.preset(name, d_eq=D_EQ)
    fig = _figure(2.2, 2.4)
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.84))
    draw_shape(ax, shape)
    draw_axes(ax, (-0.78 * reach, -0.78 * reach), 0.3 * reach)
    ax.set_xlim(-reach * 1.05, reach * 1.05)
    ax.set_ylim(-reach * 1.05, reach * 1.05)
    ax.set_aspect("equal")
    ax.set_axis_off()
    fig.suptitle(name, y=0.97, fontsize=10)
    return _save(fig, out / f"preset_{name}.png")


def render_blockiness(out: Path) -> Path:
    """A 3 x 3 table of superquadrics a:b:c = 1:1:1: n2 (x-y cross-section) across, n1 (profile
    along z) down."""
    values = (2.0, 4.0, 8.0)
    fig = _figure(3.6, 3.5)
    ax = fig.add_axes((0.0, 0.0, 1.0, 0.92))
    step = 7.0  # mm between centres
    for row, n1 in enumerate(values):
        for col, n2 in enumerate(values):
            shape = Shape.superquadric(1.0, 1.0, 1.0, n1=n1, n2=n2).with_d_eq(D_EQ)
            draw_shape(ax, shape, centre=(col * step, -row * step), resolution=6)
    for k, n in enumerate(values):
        ax.text(k * step, 0.62 * step, f"n2 = {n:g}", ha="center", fontsize=8)
        ax.text(-0.6 * step, -k * step, f"n1 = {n:g}", ha="right", va="center", fontsize=8)
    ax.set_xlim(-1.15 * step, 2.55 * step)
    ax.set_ylim(-2.55 * step, 0.8 * step)
    ax.set_aspect("equal")
    ax.set_axis_off()
    fig.suptitle("n2: x-y cross-section, n1: profile along z", fontsize=8, y=0.985)
    return _save(fig, out / "blockiness.png")


def main(argv=None) -> list[Path]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "img",
                        help="folder for the PNG files (default docs/img)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    reach = max(extent(Shape.preset(name, d_eq=D_EQ)) for name in PRESET_NAMES)
    written = [render_preset(name, args.out, reach) for name in PRESET_NAMES]
    written.append(render_blockiness(args.out))
    for path in written:
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} kB)")
    return written


if __name__ == "__main__":
    main()
