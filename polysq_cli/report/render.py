"""Pictures of the bed: one trajectory frame of a run as a shaded PNG (paper Figs. 9, 11, 13).

Contract
--------
``render_run(run_folder, stage, time, out_path, *, view, resolution, width_px, dpi)`` draws every
ACTIVE particle (``state.particles`` codes) of one frame of ``<run>/NN_<stage>/trajectory.h5`` as
its tessellated shape (``report.tessellate``), coloured by the height z of its mass centre (a
colour bar "height z [mm]", limits from the particles of that frame), with Lambert shading, and the
outline of the container and hopper from ``config.resolved.yaml``. Orthographic projection;
"side" looks along +y (x to the right, z up, in mm), "iso" from azimuth -55 deg, elevation 25 deg.
Hidden surfaces: particles that others certainly hide are skipped (``hidden_particles``, a
conservative test with inscribed spheres), back faces are culled, and the rest is drawn by the
painter's algorithm. Each mesh is a convex polyhedron, so its front faces never overlap, and
sorting all triangles by depth is right for separated particles because the triangles are small
against the particles, which barely overlap.

The PNG carries text chunks "Title", "Description" and "polysq", the last a JSON object
{"case", "stage", "frame", "time_s", "particles", "hidden", "view", "resolution"}: "particles"
counts the ACTIVE particles of the frame (all are drawn; "hidden" of them are skipped as fully
hidden), "time_s" is the frame's simulated time (s). The file is written to a
temporary name next to ``out_path`` and renamed, so a reader never sees half a picture.
Headless: the Agg canvas is used directly, pyplot and the global backend are not touched.

The run-folder helpers (``RunFolder``, ``StageTrajectory``, ``pick_frame``) are shared with
``report.export_vtk``; every user-facing failure is a one-line ``ReportError``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import yaml

from polysq_cli import __version__
from polysq_cli.io.durable import one_line
from polysq_cli.report import ReportError
from polysq_cli.report.tessellate import (DEFAULT_RESOLUTION, geometric_pose, place_meshes,
                                          shape_meshes)
from polysq_cli.state.particles import ACTIVE

VIEWS = ("side", "iso")
CONFIG_NAME = "config.resolved.yaml"
TRAJECTORY_NAME = "trajectory.h5"
PICTURES_DIR = "pictures"
COLORMAP = "viridis"

# Camera directions (unit vectors from the scene towards the viewer), world frame.
_ISO_AZIMUTH_DEG, _ISO_ELEVATION_DEG = -55.0, 25.0
_AMBIENT = 0.35
# Walls: an edge is drawn where its two faces differ by more than this angle (or on a rim).
_FEATURE_COS = math.cos(math.radians(1.0))
# Occlusion culling: inner spheres shrunk for the mesh chords; at most this many grid cells a side.
_OCCLUDER_SHRINK = 0.9
_MAX_GRID = 2000
_CULL_CHUNK = 2_000_000  # grid cells examined at once


# -- run folders ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Stage:
    """One stage folder of a run: ``path`` = <run>/NN_<name>, ``kind`` from the resolved config."""

    path: Path
    name: str
    kind: str

    @property
    def folder(self) -> str:
        return self.path.name


class RunFolder:
    """A run folder written by ``polysq run`` (see ``pipeline.runner``), read only."""

    def __init__(self, run_folder):
        self.path = Path(run_folder)
        if not self.path.is_dir():
            raise ReportError(f"run folder {self.path} does not exist; give a folder made by "
                              "`polysq run` (runs/<case>-<hash8>)")
        config = self.path / CONFIG_NAME
        try:
            self.config = yaml.safe_load(config.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ReportError(f"run folder {self.path}: {CONFIG_NAME} is missing; give a folder "
                              "made by `polysq run`") from None
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise ReportError(f"{config}: cannot be read: {one_line(exc)}") from None
        if not isinstance(self.config, dict):
            raise ReportError(f"{config}: not a resolved case (expected a mapping)")
        self.case_name = str(self.config.get("name", self.path.name))
        stages = self.config.get("stages") or []
        self.stages = []
        for k, spec in enumerate(stages):
            name = str(spec.get("name", spec.get("kind", "")))
            self.stages.append(Stage(self.path / f"{k + 1:02d}_{name}", name,
                                     str(spec.get("kind", name))))

    def stage(self, stage: str) -> Stage:
        """The stage named by a stage name ("packing"), a folder name ("01_packing") or a kind
        (when one stage has it); ``ReportError`` listing the choices otherwise."""
        choice = str(stage)
        for st in self.stages:
            if choice in (st.name, st.folder):
                return st
        by_kind = [st for st in self.stages if st.kind == choice]
        if len(by_kind) == 1:
            return by_kind[0]
        names = ", ".join(f"{st.name} ({st.folder})" for st in self.stages) or "none"
        raise ReportError(f"stage = {choice!r}: not a stage of {self.path.name}; choose one of "
                          f"{names}")

    def geometry(self):
        """The validated ``config.schema.Geometry`` of the run."""
        from polysq_cli.config.load import validate_data
        from polysq_cli.config.schema import Geometry

        try:
            return validate_data(Geometry, self.config.get("geometry", {}))
        except ValueError as exc:
            raise ReportError(f"{self.path / CONFIG_NAME}: geometry is not valid: "
                              f"{one_line(exc)}") from None


class StageTrajectory:
    """Frame-by-frame reader of a stage's trajectory.h5 (layout: ``io.trajectory``).

    Reads the frame times and static group on opening and one frame per ``frame`` call, so a
    picture of a long run does not load every frame.
    """

    def __init__(self, stage: Stage):
        from polysq_cli.io.trajectory import FORMAT, complete_frames

        self.stage = stage
        self.path = stage.path / TRAJECTORY_NAME
        if not self.path.is_file():
            raise ReportError(f"stage {stage.name}: {self.path} does not exist; run the case "
                              "(polysq run) until this stage has written frames")
        try:
            with h5py.File(self.path, "r") as f:
                if f.attrs.get("format") != FORMAT:
                    raise ReportError(f"{self.path} is not a polysq trajectory")
                fr = f["frames"]
                # A writer killed in a flush may leave any frame dataset one frame longer than
                # the others (io.trajectory): only the frames all of them hold are complete.
                self.time = fr["time"][:complete_frames(fr)]
                self.static = {name: ds[()] for name, ds in f["static"].items()}
        except (OSError, KeyError) as exc:
            raise ReportError(f"{self.path} cannot be read: {one_line(exc)}") from None
        if self.time.shape[0] == 0:
            raise ReportError(f"stage {stage.name}: {self.path} holds no frames yet")

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    def frame(self, k: int) -> dict:
        """Frame ``k``: {"time": s, "pos" (N, 3) m, "quat" (N, 4), "vel" (N, 3) m/s,
        "status" (N,) int8}."""
        try:
            with h5py.File(self.path, "r") as f:
                fr = f["frames"]
                out = {name: fr[name][k] for name in ("pos", "quat", "vel", "status")}
        except (OSError, KeyError) as exc:
            raise ReportError(f"{self.path} cannot be read: {one_line(exc)}") from None
        out["time"] = float(self.time[k])
        return out


def pick_frame(times: np.ndarray, time: float | None) -> int:
    """Index of the frame nearest to ``time`` (s); the last frame for None. A time more than
    half a frame interval outside the frames is a ``ReportError``."""
    if time is None:
        return int(times.shape[0] - 1)
    try:
        t = float(time)
    except (TypeError, ValueError):
        raise ReportError(f"time = {time!r}: must be a number of seconds") from None
    half = 0.5 * float(np.median(np.diff(times))) if times.shape[0] > 1 else 0.0
    slack = half + 1e-9 * max(1.0, abs(float(times[-1])))
    if not (math.isfinite(t) and times[0] - slack <= t <= times[-1] + slack):
        raise ReportError(f"time = {time!r} s: outside the frames of this stage; choose a time "
                          f"in [{times[0]:.6g}, {times[-1]:.6g}] s")
    return int(np.argmin(np.abs(times - t)))


def write_atomic_bytes(path: Path, write) -> None:
    """Call ``write(fileobj)`` on a temporary file next to ``path``, then rename it to ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def check_resolution(resolution) -> int:
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) \
            or resolution < 1:
        raise ReportError(f"resolution = {resolution!r}: must be an integer >= 1 (cells per "
                          f"octant edge; default {DEFAULT_RESOLUTION})")
    return int(resolution)


# -- camera and walls ----------------------------------------------------------------------------
def camera(view: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(towards_viewer, right, up) unit vectors of an orthographic view, world frame."""
    if view == "side":
        return np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    az, el = math.radians(_ISO_AZIMUTH_DEG), math.radians(_ISO_ELEVATION_DEG)
    c = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.cross([0.0, 0.0, 1.0], c)
    right /= np.linalg.norm(right)
    return c, right, np.cross(c, right)


def wall_outline(geometry) -> np.ndarray:
    """(E, 2, 3) segments, m: the rims and creases of the container and hopper walls."""
    from polysq_cli.geometry.mesh import build_walls

    walls = build_walls(geometry)
    et = walls.edge_triangles
    rim = (et[:, 0] < 0) | (et[:, 1] < 0)
    cos = np.einsum("ij,ij->i", walls.normals[et[:, 0]], walls.normals[et[:, 1]])
    feature = rim | (cos < _FEATURE_COS)
    return walls.vertices[walls.edges[feature]]


# -- drawing -------------------------------------------------------------------------------------
def _check_options(view, width_px, dpi) -> None:
    if view not in VIEWS:
        raise ReportError(f"view = {view!r}: unknown; choose one of {', '.join(VIEWS)}")
    if isinstance(width_px, bool) or not isinstance(width_px, (int, np.integer)) \
            or not 200 <= width_px <= 20000:
        raise ReportError(f"width_px = {width_px!r}: must be an integer from 200 to 20000")
    if isinstance(dpi, bool) or not isinstance(dpi, (int, float)) or not 20 <= dpi <= 1200:
        raise ReportError(f"dpi = {dpi!r}: must be a number from 20 to 1200")


def _default_path(run: RunFolder, stage: Stage, time_s: float) -> Path:
    return run.path / PICTURES_DIR / f"{stage.folder}_t{time_s:.4f}s.png"


def render_run(run_folder, stage: str = "packing", time: float | None = None, out_path=None, *,
               view: str = "side", resolution: int = DEFAULT_RESOLUTION, width_px: int = 1200,
               dpi: float = 150) -> Path:
    """Draw one frame of a run's stage as a PNG and return its path.

    Parameters
    ----------
    run_folder : run folder of ``polysq run`` (runs/<case>-<hash8>).
    stage : stage name ("packing", "discharge"), folder name ("01_packing") or kind.
    time : simulated time in s; the nearest frame is drawn. None: the last frame.
    out_path : the .png to write; a directory gets the default name; None:
        <run>/pictures/<NN_stage>_t<time>s.png. Parent folders are created.
    view : "side" (along +y, x-z plane) or "iso".
    resolution : tessellation cells per octant edge (48 r^2 triangles per particle).
    width_px : picture width in pixels.
    dpi : dots per inch (scales text and line widths against the pixel size).

    Returns
    -------
    Path of the written PNG.
    """
    _check_options(view, width_px, dpi)
    resolution = check_resolution(resolution)
    run = RunFolder(run_folder)
    st = run.stage(stage)
    traj = StageTrajectory(st)
    k = pick_frame(traj.time, time)
    fr = traj.frame(k)
    t_s = fr["time"]

    if out_path is None:
        path = _default_path(run, st, t_s)
    else:
        path = Path(out_path)
        if path.is_dir():
            path = path / _default_path(run, st, t_s).name
        elif path.suffix.lower() != ".png":
            raise ReportError(f"output = {str(path)!r}: must be a .png file or a directory")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"output = {str(path)!r}: cannot create its folder: "
                          f"{exc.strerror}") from None

    active = np.flatnonzero(fr["status"] == ACTIVE)
    drawn, pm = _front_meshes(traj.static, fr, active, view, resolution)
    outline = wall_outline(run.geometry())
    z_mm = 1e3 * fr["pos"][:, 2]
    lo, hi = (float(z_mm[active].min()), float(z_mm[active].max())) if active.size \
        else (0.0, 1.0)
    fig = _draw(pm, z_mm[drawn], (lo, hi), outline, view, width_px, dpi,
                f"{run.case_name}: {st.name}, t = {t_s:.4f} s, {active.size} particles")
    info = {"case": run.case_name, "stage": st.name, "frame": k, "time_s": t_s,
            "particles": int(active.size), "hidden": int(active.size - drawn.size),
            "view": view, "resolution": resolution}
    metadata = {"Title": f"{run.case_name} {st.name} t = {t_s:.6g} s",
                "Description": f"{active.size} active particles, frame {k} at t = {t_s:.9g} s",
                "Software": f"polysq {__version__}", "polysq": json.dumps(info)}
    try:
        write_atomic_bytes(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi,
                                                        metadata=metadata))
    except OSError as exc:
        raise ReportError(f"output = {str(path)!r}: cannot write: {exc.strerror}") from None
    return path


def _front_meshes(static: dict, fr: dict, active: np.ndarray, view: str, resolution: int):
    """(rows, meshes): the ACTIVE particles not certainly hidden by others, and their meshes."""
    towards, right, up = camera(view)
    sid = static["shape_id"][active]
    origin, _ = geometric_pose(fr["pos"][active], fr["quat"][active], sid, static["centroid"],
                               static["q_principal"])
    semi = np.atleast_2d(static["semi_axes"])
    blockiness = np.atleast_2d(static["blockiness"])
    inner = semi.min(axis=1)[sid]
    outer = np.array([_bounding_radius(a, n) for a, n in zip(semi, blockiness)])[sid]
    drawn = active[~hidden_particles(origin, inner, outer, towards, right, up)]
    meshes = shape_meshes(semi, blockiness, resolution)
    return drawn, place_meshes(meshes, static["shape_id"][drawn], fr["pos"][drawn],
                               fr["quat"][drawn], static["centroid"], static["q_principal"])


def _bounding_radius(semi_axes, blockiness) -> float:
    """Radius (m) of the smallest sphere about the geometric origin holding the shape."""
    from polysq_cli.shapes.shape import Shape

    return Shape(*(float(a) for a in semi_axes), n1=float(blockiness[0]),
                 n2=float(blockiness[1])).bounding_radius


def hidden_particles(origin: np.ndarray, inner: np.ndarray, outer: np.ndarray,
                     towards: np.ndarray, right: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(N,) bool: particles that other particles certainly hide in an orthographic view.

    Each body holds the sphere of radius ``inner`` (the smallest semi-axis: with n1, n2 >= 2
    every octant holds its ellipsoid) about its geometric origin and lies in the sphere of radius
    ``outer``. On a square grid in the picture plane, each cell fully inside an inner sphere's
    disc gets the depth of that sphere's front surface there (the largest over the spheres); a
    particle is hidden when every cell under the square round its outer disc lies in front of its
    own frontmost point. The inner spheres are shrunk by ``_OCCLUDER_SHRINK`` so that the
    inscribed mesh, whose chords cut slightly into the body, still covers them.

    Parameters
    ----------
    origin : (N, 3) geometric origins, m, world.
    inner, outer : (N,) radii of the inscribed and circumscribed spheres about them, m.
    towards, right, up : unit vectors of the view (``camera``).
    """
    n = origin.shape[0]
    if n < 2:
        return np.zeros(n, bool)
    X, Y, t = origin @ right, origin @ up, origin @ towards
    rho = _OCCLUDER_SHRINK * inner
    # Cells of half a typical inner radius; bodies much thinner than they are long (hemisphere
    # preset) then occlude nothing, and the grid stays small.
    h = max(0.5 * float(np.median(rho)), 0.1 * float(np.median(outer)))
    x0, y0 = (X - outer).min() - h, (Y - outer).min() - h
    span = max((X + outer).max() - x0, (Y + outer).max() - y0) + h
    h = max(h, span / _MAX_GRID)
    nx = int(((X + outer).max() - x0) / h) + 2
    ny = int(((Y + outer).max() - y0) / h) + 2
    ci = ((X - x0) / h).astype(np.int64)
    cj = ((Y - y0) / h).astype(np.int64)

    def windows(m):
        """(rows, I, J, in_grid) for chunks of particles: (2m+1)^2 cells round each centre cell,
        chunked so that a few large particles in a bed of small ones cannot exhaust memory."""
        off = np.arange(-m, m + 1)
        step = max(1, _CULL_CHUNK // off.size**2)
        for lo in range(0, n, step):
            rows = slice(lo, min(lo + step, n))
            I, J = np.broadcast_arrays(ci[rows, None, None] + off[None, :, None],
                                       cj[rows, None, None] + off[None, None, :])
            yield rows, I, J, (I >= 0) & (I < nx) & (J >= 0) & (J < ny)

    occ = np.full((nx, ny), -np.inf)
    for rows, I, J, ok in windows(int(np.ceil(rho.max() / h)) + 1):
        Xc, Yc, r2 = X[rows, None, None], Y[rows, None, None], (rho[rows] ** 2)[:, None, None]
        dx = np.maximum(np.abs(x0 + I * h - Xc), np.abs(x0 + (I + 1) * h - Xc))
        dy = np.maximum(np.abs(y0 + J * h - Yc), np.abs(y0 + (J + 1) * h - Yc))
        far2 = dx * dx + dy * dy
        inside = ok & (far2 < r2)
        front = t[rows, None, None] + np.sqrt(np.maximum(r2 - far2, 0.0))
        np.maximum.at(occ, (I[inside], J[inside]), front[inside])

    hidden = np.zeros(n, bool)
    for rows, I, J, ok in windows(int(np.ceil(outer.max() / h)) + 1):
        Xc, Yc, R = X[rows, None, None], Y[rows, None, None], outer[rows, None, None]
        under = ok & (x0 + (I + 1) * h > Xc - R) & (x0 + I * h < Xc + R) \
            & (y0 + (J + 1) * h > Yc - R) & (y0 + J * h < Yc + R)
        cover = np.where(under, occ[np.clip(I, 0, nx - 1), np.clip(J, 0, ny - 1)], np.inf)
        hidden[rows] = cover.min(axis=(1, 2)) > t[rows] + outer[rows]
    return hidden


def _draw(pm, z_mm: np.ndarray, z_range: tuple[float, float], outline: np.ndarray, view: str,
          width_px: int, dpi: float, title: str):
    """The figure: shaded particle triangles (painter's order), wall outline, colour bar.

    ``z_mm`` is the mass-centre height of each particle of ``pm`` (mm), ``z_range`` the colour
    limits (mm).
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    towards, right, up = camera(view)
    tri = pm.triangles
    p0, p1, p2 = (pm.vertices[tri[:, j]] for j in range(3))
    visible = np.einsum("ij,j->i", np.cross(p1 - p0, p2 - p0), towards) > 0.0
    del p0, p1, p2
    tri = tri[visible]
    owner = pm.triangle_owner[visible]
    nrm = pm.normals[tri].sum(axis=1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    light = towards + 0.6 * up - 0.4 * right
    light /= np.linalg.norm(light)
    shade = _AMBIENT + (1.0 - _AMBIENT) * np.clip(nrm @ light, 0.0, 1.0)

    lo, hi = z_range
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    norm = Normalize(lo, hi)
    cmap = colormaps[COLORMAP]
    rgba = cmap(norm(z_mm))[owner]
    rgba[:, :3] *= shade[:, None]

    # Painter's algorithm: farthest first (smallest component towards the viewer).
    order = np.argsort(pm.vertices[tri].mean(axis=1) @ towards, kind="stable")
    screen = np.stack([pm.vertices @ right, pm.vertices @ up], axis=-1) * 1e3
    polys = screen[tri[order]]
    rgba = rgba[order]

    seg = np.stack([outline @ right, outline @ up], axis=-1) * 1e3
    mid_depth = outline.mean(axis=1) @ towards
    behind = mid_depth < 0.5 * (mid_depth.min() + mid_depth.max()) - 1e-12
    pts = np.concatenate([seg.reshape(-1, 2), screen])
    xmin, ymin = pts.min(axis=0)
    xmax, ymax = pts.max(axis=0)
    pad = 0.03 * max(xmax - xmin, ymax - ymin)
    xmin, xmax, ymin, ymax = xmin - pad, xmax + pad, ymin - pad, ymax + pad

    # Fixed margins (inches) instead of a layout engine: a layout pass would draw the millions of
    # triangles an extra time. The width is width_px; the height follows the scene.
    left, right_m, bottom, top = 0.75, 1.25, 0.6, 0.45
    width_in = width_px / dpi
    ax_w = max(width_in - left - right_m, 0.3 * width_in)
    ax_h = ax_w * min(max((ymax - ymin) / (xmax - xmin), 0.3), 4.0)
    height_in = ax_h + bottom + top
    fig = Figure(figsize=(width_in, height_in), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((left / width_in, bottom / height_in, ax_w / width_in, ax_h / height_in))
    cax = fig.add_axes(((left + ax_w + 0.2) / width_in, (bottom + 0.1 * ax_h) / height_in,
                        0.18 / width_in, 0.8 * ax_h / height_in))
    ax.add_collection(LineCollection(seg[behind], colors="0.55", linewidths=0.8, zorder=1),
                      autolim=False)
    # Edges in the face colour close the hairline seams that antialiasing leaves between faces.
    ax.add_collection(PolyCollection(polys, facecolors=rgba, edgecolors=rgba, linewidths=0.25,
                                     zorder=2), autolim=False)
    ax.add_collection(LineCollection(seg[~behind], colors="0.25", linewidths=1.0, zorder=3),
                      autolim=False)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal", adjustable="datalim")
    if view == "side":
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("z [mm]")
    else:
        ax.set_axis_off()
    ax.set_title(title)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=cax, label="height z [mm]")
    return fig
