"""ParaView export of a run: particle surfaces per trajectory frame as VTK XML PolyData.

Contract
--------
``export_vtk(run_folder, out_dir, stage, every, resolution)`` writes, under ``out_dir``
(default <run>/vtk/):

* ``NN_<stage>/NN_<stage>_FFFFF.vtp`` for the exported frames FFFFF of each stage: the tessellated
  surfaces (``report.tessellate``) of the particles ACTIVE in that frame, one closed triangle
  mesh per particle. Point data, constant over each particle's vertices: ``particle_id`` (Int64,
  the particle's row in the trajectory, stable over frames and stages), ``shape_id`` (Int64),
  ``velocity`` (Float64 x 3, m/s, of the mass centre), ``speed`` (Float64, m/s), ``height_z``
  (Float64, m, mass-centre z); plus ``Normals`` (Float32 x 3, outward unit, for smooth shading).
  Points are Float32 in m, world frame. Field data ``TimeValue`` (s) holds the frame's time.
* ``walls.vtp``: the container and hopper (the gate, which the discharge removes, is left out).
* one collection ``run.pvd`` (``<stage folder>.pvd`` when ``stage`` is given) listing every
  exported frame with ``timestep`` = its simulated time in s.

Why one collection over the stages: the trajectory times are the run's simulated time, which
continues from packing into discharge, so one time line is exact; ParaView then plays the whole
run as one animation (two collections would each hold their last frame on screen outside their
own time range).

Format: ``<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian"
header_type="UInt64" compressor="vtkZLibDataCompressor">``, every DataArray inline,
``format="binary"``: base64 of the UInt64 block header [blocks, block size, last partial block
size, compressed sizes...] followed by base64 of the zlib blocks, as VTK itself writes. Every file
is written to a temporary name and renamed; the collection is written last, so it never lists a
missing frame.
"""

from __future__ import annotations

import base64
import zlib
from pathlib import Path

import numpy as np

from polysq_cli.report import ReportError
from polysq_cli.report.render import (TRAJECTORY_NAME, RunFolder, StageTrajectory,
                                      check_resolution, write_atomic_bytes)
from polysq_cli.report.tessellate import place_meshes, shape_meshes
from polysq_cli.state.particles import ACTIVE

VTK_DIR = "vtk"
WALLS_NAME = "walls.vtp"
RUN_COLLECTION = "run.pvd"
DEFAULT_EXPORT_RESOLUTION = 3
"""Cells per octant edge: 218 points per particle, about 57 MB per frame of 6000 particles (the
Float32 points and normals dominate); smooth with the normals in ParaView."""
_BLOCK = 1 << 20  # uncompressed bytes per zlib block (VTK's reader decompresses block by block)
_ZLIB_LEVEL = 1  # the per-particle constant arrays compress well at any level; 1 is fastest
_VTK_TYPES = {np.dtype(np.float32): "Float32", np.dtype(np.float64): "Float64",
              np.dtype(np.int32): "Int32", np.dtype(np.int64): "Int64"}


def _binary(values: np.ndarray) -> bytes:
    """Inline base64 content of one DataArray (zlib blocks behind a UInt64 header)."""
    raw = np.ascontiguousarray(values).astype(values.dtype.newbyteorder("<"), copy=False)
    raw = raw.tobytes()
    blocks = [zlib.compress(raw[k:k + _BLOCK], _ZLIB_LEVEL) for k in range(0, len(raw), _BLOCK)]
    header = np.array([len(blocks), _BLOCK, len(raw) % _BLOCK] + [len(b) for b in blocks],
                      dtype="<u8")
    return base64.b64encode(header.tobytes()) + base64.b64encode(b"".join(blocks))


def _data_array(name: str | None, values: np.ndarray, extra: str = "") -> bytes:
    values = np.asarray(values)
    comps = values.shape[1] if values.ndim == 2 else 1
    attrs = f' type="{_VTK_TYPES[values.dtype]}"'
    if name is not None:
        attrs += f' Name="{name}"'
    attrs += f' NumberOfComponents="{comps}"{extra} format="binary"'
    return b"<DataArray" + attrs.encode() + b">" + _binary(values) + b"</DataArray>\n"


def polydata_bytes(points: np.ndarray, triangles: np.ndarray, point_data: dict[str, np.ndarray],
                   *, normals: np.ndarray | None = None, cell_data: dict | None = None,
                   time: float | None = None) -> bytes:
    """A complete .vtp file of a triangle mesh.

    Parameters
    ----------
    points : (P, 3) m; written as Float32.
    triangles : (T, 3) int, indices into ``points``; written as Int32 when 3 T < 2^31.
    point_data, cell_data : name -> (P,) / (P, k) resp. (T,) arrays, float32/float64/int64.
    normals : (P, 3) unit outward vertex normals, or None.
    time : the dataset's time in s (field data ``TimeValue``), or None.
    """
    P, T = points.shape[0], triangles.shape[0]
    # Int32 cell indices when they fit: a third of an Int64 file is connectivity and offsets.
    index = np.int32 if 3 * T < 2**31 else np.int64
    out = [b'<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" '
           b'byte_order="LittleEndian" header_type="UInt64" '
           b'compressor="vtkZLibDataCompressor">\n<PolyData>\n']
    if time is not None:
        out += [b"<FieldData>\n",
                _data_array("TimeValue", np.array([time], np.float64), ' NumberOfTuples="1"'),
                b"</FieldData>\n"]
    out.append(f'<Piece NumberOfPoints="{P}" NumberOfVerts="0" NumberOfLines="0" '
               f'NumberOfStrips="0" NumberOfPolys="{T}">\n'.encode())
    out.append(b'<PointData Normals="Normals">\n' if normals is not None else b"<PointData>\n")
    if normals is not None:
        out.append(_data_array("Normals", normals.astype(np.float32)))
    out += [_data_array(name, arr) for name, arr in point_data.items()]
    out.append(b"</PointData>\n<CellData>\n")
    out += [_data_array(name, arr) for name, arr in (cell_data or {}).items()]
    out += [b"</CellData>\n<Points>\n", _data_array(None, points.astype(np.float32)),
            b"</Points>\n<Polys>\n",
            _data_array("connectivity", triangles.astype(index).ravel()),
            _data_array("offsets", 3 * np.arange(1, T + 1, dtype=index)),
            b"</Polys>\n</Piece>\n</PolyData>\n</VTKFile>\n"]
    return b"".join(out)


def collection_bytes(entries: list[tuple[float, str]]) -> bytes:
    """A .pvd collection of (time in s, file path relative to the .pvd) entries."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="1.0" byte_order="LittleEndian" '
             'header_type="UInt64">', "<Collection>"]
    lines += [f'<DataSet timestep="{t!r}" group="" part="0" file="{f}"/>' for t, f in entries]
    lines += ["</Collection>", "</VTKFile>", ""]
    return "\n".join(lines).encode()


def _write(path: Path, data: bytes) -> Path:
    try:
        write_atomic_bytes(path, lambda fh: fh.write(data))
    except OSError as exc:
        raise ReportError(f"output = {str(path.parent)!r}: cannot write {path.name}: "
                          f"{exc.strerror}") from None
    return path


def _frames(n_frames: int, every: int) -> list[int]:
    """Every ``every``-th frame from the first, and always the last (the final state)."""
    ks = list(range(0, n_frames, every))
    if ks[-1] != n_frames - 1:
        ks.append(n_frames - 1)
    return ks


def export_vtk(run_folder, out_dir=None, stage: str | None = None, every: int = 1,
               resolution: int = DEFAULT_EXPORT_RESOLUTION) -> list[Path]:
    """Write ParaView files of a run (see the module docstring) and return their paths.

    Parameters
    ----------
    run_folder : run folder of ``polysq run`` (runs/<case>-<hash8>).
    out_dir : folder to write; created. None: <run_folder>/vtk.
    stage : stage name ("packing", "discharge"), folder name ("01_packing") or kind; None:
        every stage that has written frames, in run order.
    every : export every ``every``-th frame (and the last one), integer >= 1.
    resolution : tessellation cells per octant edge (24 r^2 + 2 points per particle).

    Returns
    -------
    The written paths: the frame .vtp files in time order, then walls.vtp, then the .pvd.
    """
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ReportError(f"every = {every!r}: must be an integer >= 1 (1 exports every frame)")
    resolution = check_resolution(resolution)
    run = RunFolder(run_folder)
    if stage is None:
        stages = [st for st in run.stages if (st.path / TRAJECTORY_NAME).is_file()]
        if not stages:
            raise ReportError(f"run folder {run.path}: no stage has written a trajectory yet; "
                              "run the case first (polysq run)")
    else:
        stages = [run.stage(stage)]
    out = run.path / VTK_DIR if out_dir is None else Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"output = {str(out)!r}: cannot create the folder: "
                          f"{exc.strerror}") from None

    written, entries = [], []
    for st in stages:
        traj = StageTrajectory(st)
        static = traj.static
        meshes = shape_meshes(static["semi_axes"], static["blockiness"], resolution)
        (out / st.folder).mkdir(exist_ok=True)
        for k in _frames(traj.n_frames, int(every)):
            fr = traj.frame(k)
            act = np.flatnonzero(fr["status"] == ACTIVE)
            pm = place_meshes(meshes, static["shape_id"][act], fr["pos"][act], fr["quat"][act],
                              static["centroid"], static["q_principal"])
            rows = act[pm.vertex_owner]
            vel = fr["vel"][rows].astype(np.float64)
            data = {"particle_id": rows.astype(np.int64),
                    "shape_id": static["shape_id"][rows].astype(np.int64),
                    "velocity": vel, "speed": np.linalg.norm(vel, axis=1),
                    "height_z": fr["pos"][rows, 2].astype(np.float64)}
            rel = f"{st.folder}/{st.folder}_{k:05d}.vtp"
            written.append(_write(out / rel, polydata_bytes(
                pm.vertices, pm.triangles, data, normals=pm.normals, time=fr["time"])))
            entries.append((fr["time"], rel))

    written.append(_write(out / WALLS_NAME, _walls_bytes(run)))
    name = RUN_COLLECTION if stage is None else f"{stages[0].folder}.pvd"
    written.append(_write(out / name, collection_bytes(entries)))
    return written


def _walls_bytes(run: RunFolder) -> bytes:
    """walls.vtp: the container and hopper triangles (no gate), with a cell array ``wall_id``
    indexing ("container", "hopper")."""
    from polysq_cli.geometry.mesh import build_walls

    geometry = run.geometry()
    walls = build_walls(geometry.model_copy(update={"gate": geometry.gate.model_copy(
        update={"enabled": False})}))
    return polydata_bytes(walls.vertices, walls.triangles, {},
                          cell_data={"wall_id": walls.wall_id.astype(np.int64)})
