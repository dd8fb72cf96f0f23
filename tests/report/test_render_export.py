"""Tessellation, pictures of the bed and ParaView export (report.tessellate, render, export_vtk).

Geometry is checked against the engine's own definitions (the numba gauge, ``geometric_pose``,
the exact mass properties); render and export against a real tiny run of 20 pebbles, made once
per module (about 8 s).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numba
import numpy as np
import pytest
import yaml

from polysq_cli.config.load import parse_case
from polysq_cli.io.trajectory import read_trajectory
from polysq_cli.kernels.pose import geometric_pose as kernel_pose
from polysq_cli.kernels.shapefn import polysq_gauge_grad
from polysq_cli.pipeline.runner import run_case
from polysq_cli.report import ReportError
from polysq_cli.report.export_vtk import export_vtk
from polysq_cli.report.render import camera, hidden_particles, render_run
from polysq_cli.report.tessellate import (geometric_pose, place_meshes, shape_mesh,
                                          shape_meshes, volume_centroid)
from polysq_cli.shapes.shape import Shape
from polysq_cli.state.particles import ACTIVE

DATA = Path(__file__).resolve().parents[1] / "data"

SHAPES = {
    "sphere": Shape.preset("sphere"),
    "cube": Shape.preset("cube"),  # n1 = n2 = 6
    "cylinder": Shape.preset("cylinder"),  # n1 = 6 != n2 = 2: catches swapped exponents
    "pebble": Shape.preset("pebble"),
    "hemisphere": Shape.preset("hemisphere"),
    "eighth_cylinder": Shape.preset("eighth_cylinder"),
}


def _random_quats(n: int, rng) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# -- tessellation ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(SHAPES))
def test_vertices_on_surface_normals_and_watertight(name):
    sh = SHAPES[name]
    mesh = shape_mesh(sh.semi_axes, sh.n1, sh.n2, resolution=3)
    g = np.array([polysq_gauge_grad(x, y, z, sh.semi_axes, sh.n1, sh.n2)
                  for x, y, z in mesh.vertices])
    np.testing.assert_allclose(g[:, 0], 1.0, atol=1e-12)
    grad = g[:, 1:] / np.linalg.norm(g[:, 1:], axis=1, keepdims=True)
    np.testing.assert_allclose(np.einsum("ij,ij->i", grad, mesh.normals), 1.0, atol=1e-12)
    # Closed and consistently oriented: every directed edge once, and its reverse once.
    t = mesh.triangles
    directed = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)
    assert {tuple(e) for e in directed} == {tuple(e) for e in directed[:, ::-1]}
    n_edges = len(directed) // 2
    assert len(mesh.vertices) - n_edges + len(t) == 2  # Euler characteristic of a sphere
    # Outward: positive volume; counts as documented.
    assert volume_centroid(mesh.vertices, t)[0] > 0
    assert (len(mesh.vertices), len(t)) == (24 * 9 + 2, 48 * 9)


@pytest.mark.parametrize("name", ["sphere", "cube", "pebble", "hemisphere"])
def test_mesh_volume_and_centroid_converge(name):
    sh = SHAPES[name]
    mp = sh.mass_properties(1.0)
    errors = []
    for r in (2, 4, 8):
        mesh = shape_mesh(sh.semi_axes, sh.n1, sh.n2, r)
        vol, centroid = volume_centroid(mesh.vertices, mesh.triangles)
        errors.append(abs(vol / mp.volume - 1.0))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.01
    assert np.linalg.norm(centroid - mp.centroid) < 2e-3 * mp.d_eq


def test_pose_matches_engine_kernel():
    rng = np.random.default_rng(7)
    shapes = [SHAPES["pebble"].with_d_eq(0.004), SHAPES["eighth_cylinder"].with_d_eq(0.003)]
    mps = [s.mass_properties(2500.0) for s in shapes]
    centroid = np.array([m.centroid for m in mps])
    q_principal = np.array([m.q_principal for m in mps])
    n = 40
    pos = rng.uniform(-0.02, 0.02, (n, 3))
    quat = _random_quats(n, rng)
    sid = rng.integers(0, 2, n).astype(np.int64)
    origin_k, rot_k = np.empty((n, 3)), np.empty((n, 9))
    kernel_pose(pos, quat, sid, centroid, q_principal, origin_k, rot_k)
    origin, rot = geometric_pose(pos, quat, sid, centroid, q_principal)
    np.testing.assert_allclose(origin, origin_k, atol=1e-15)
    np.testing.assert_allclose(rot.reshape(n, 9), rot_k, atol=1e-15)


def test_placed_mesh_centroid_is_the_mass_centre():
    rng = np.random.default_rng(3)
    shapes = [SHAPES["pebble"].with_d_eq(0.004), Shape.preset("eighth_ellipsoid", d_eq=0.004)]
    mps = [s.mass_properties(2500.0) for s in shapes]
    meshes = [shape_mesh(s.semi_axes, s.n1, s.n2, 8) for s in shapes]
    n = 6
    sid = np.arange(n) % 2
    pos = rng.uniform(-0.05, 0.05, (n, 3))
    pm = place_meshes(meshes, sid, pos, _random_quats(n, rng),
                      np.array([m.centroid for m in mps]), np.array([m.q_principal for m in mps]))
    for k in range(n):
        tri = pm.triangles[pm.triangle_owner == k]
        vol, c = volume_centroid(pm.vertices, tri)
        assert vol == pytest.approx(mps[sid[k]].volume, rel=0.01)
        # The offset x_c is about 0.15 d_eq: a wrong sign or rotation of it would show.
        assert np.linalg.norm(mps[sid[k]].centroid) > 0.1 * 0.004
        assert np.linalg.norm(c - pos[k]) < 2e-3 * 0.004


def test_hidden_particles_are_really_hidden():
    """Every sphere the cull drops is behind other spheres on every ray to the viewer."""
    rng = np.random.default_rng(11)
    n, r = 1500, 0.001
    centres = rng.uniform(0.0, 0.015, (n, 3))
    radii = rng.uniform(0.5, 1.0, n) * r
    for view in ("side", "iso"):
        towards, right, up = camera(view)
        hidden = hidden_particles(centres, radii, radii, towards, right, up)
        assert 0.2 * n < hidden.sum() < n
        for k in np.flatnonzero(hidden):
            # Points of the front hemisphere of sphere k, the only ones that could be seen.
            d = rng.normal(size=(64, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            d[d @ towards < 0] *= -1.0
            p = centres[k] + radii[k] * d
            rel = centres[None, :, :] - p[:, None, :]
            along = rel @ towards
            miss2 = np.einsum("ijk,ijk->ij", rel, rel) - along**2
            blocked = (miss2 < radii**2) & (along + np.sqrt(np.maximum(radii**2 - miss2, 0)) > 0)
            blocked[:, k] = False
            assert blocked.any(axis=1).all(), (view, k)


# -- a real run -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    """20 pebbles in two insertion batches (frame 0 has 10 waiting), 0.12 s of packing, and a
    discharge that stops at 95 % discharged: frames with WAITING and DISCHARGED particles."""
    data = yaml.safe_load((DATA / "tiny_spheres.yaml").read_text())
    data["name"] = "tiny-report"
    data["species"][0].update(shape={"preset": "pebble"}, count=20)
    data["stages"][0]["insertion"].update(batch_size=10, interval=0.02)
    data["stages"][0]["stop"]["max_time"] = 0.12
    data["stages"][1]["stop"]["max_time"] = 0.15
    data["output"]["directory"] = str(tmp_path_factory.mktemp("runs"))
    case, _ = parse_case(yaml.safe_dump(data))
    # numba's parallel broadphase thrashes when another process shares the cores; a 20-particle
    # case gains nothing from threads.
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        run_case(case)
    finally:
        numba.set_num_threads(threads)
    (folder,) = Path(data["output"]["directory"]).iterdir()
    return folder


def _trajectory(run_folder: Path, stage: str) -> dict:
    return read_trajectory(run_folder / stage / "trajectory.h5")


def _png_info(path: Path) -> dict:
    from PIL import Image

    with Image.open(path) as im:
        pixels = np.asarray(im.convert("RGB"), dtype=float)
        info = json.loads(im.text["polysq"])
    info["pixel_std"] = float(pixels.std(axis=(0, 1)).max())
    return info


def test_run_centroids_match_stored_mass_centres(run_folder):
    traj = _trajectory(run_folder, "02_discharge")
    st = traj["static"]
    meshes = shape_meshes(st["semi_axes"], st["blockiness"], 6)
    pm = place_meshes(meshes, st["shape_id"], traj["pos"][0], traj["quat"][0], st["centroid"],
                      st["q_principal"])
    d_eq = 2.0 * st["r_eq"]
    for k in range(traj["pos"].shape[1]):
        _, c = volume_centroid(pm.vertices, pm.triangles[pm.triangle_owner == k])
        assert np.linalg.norm(c - traj["pos"][0, k]) < 3e-3 * d_eq[k]


def test_render_first_packing_frame_side(run_folder, tmp_path):
    traj = _trajectory(run_folder, "01_packing")
    n_active = int((traj["status"][0] == ACTIVE).sum())
    assert 0 < n_active < traj["status"].shape[1]  # WAITING particles are not drawn
    out = render_run(run_folder, "packing", 0.0, tmp_path / "bed.png", width_px=400, dpi=80)
    assert out == tmp_path / "bed.png"
    info = _png_info(out)
    assert info["particles"] == n_active
    assert info["time_s"] == pytest.approx(traj["time"][0])
    assert info["frame"] == 0 and info["stage"] == "packing" and info["case"] == "tiny-report"
    assert info["pixel_std"] > 10.0
    assert not list(tmp_path.glob(".*.tmp"))


def test_render_last_discharge_frame_iso_default_path(run_folder):
    traj = _trajectory(run_folder, "02_discharge")
    assert (traj["status"][-1] != ACTIVE).any()  # discharged particles are not drawn
    out = render_run(run_folder, "02_discharge", view="iso", resolution=2, width_px=400, dpi=80)
    assert out.parent == run_folder / "pictures" and out.is_file()
    info = _png_info(out)
    assert info["particles"] == int((traj["status"][-1] == ACTIVE).sum())
    assert info["time_s"] == pytest.approx(traj["time"][-1])
    assert info["view"] == "iso" and info["pixel_std"] > 10.0


def test_render_nearest_frame(run_folder, tmp_path):
    times = _trajectory(run_folder, "01_packing")["time"]
    t = 0.6 * times[1] + 0.4 * times[2]
    info = _png_info(render_run(run_folder, "packing", t, tmp_path, width_px=300, dpi=60,
                                resolution=1))
    assert info["frame"] == 1


@pytest.mark.parametrize("kwargs, option", [
    (dict(run_folder="missing-run"), "run folder"),
    (dict(stage="filling"), "stage"),
    (dict(time=99.0), "time"),
    (dict(time=-1.0), "time"),
    (dict(view="top"), "view"),
    (dict(resolution=0), "resolution"),
    (dict(width_px=10), "width_px"),
    (dict(out_path="bed.jpg"), "output"),
])
def test_render_errors(run_folder, tmp_path, kwargs, option):
    args = dict(run_folder=run_folder, stage="packing", out_path=tmp_path / "x.png")
    args.update(kwargs)
    if args["run_folder"] == "missing-run":
        args["run_folder"] = tmp_path / "missing-run"
    with pytest.raises(ReportError) as err:
        render_run(args.pop("run_folder"), **args)
    message = str(err.value)
    assert message.startswith(option) and "\n" not in message


def _read_vtp(path: Path):
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0
    out = reader.GetOutput()
    pd = out.GetPointData()
    arrays = {pd.GetArrayName(i): vtk_to_numpy(pd.GetArray(i))
              for i in range(pd.GetNumberOfArrays())}
    fd = out.GetFieldData()
    time = vtk_to_numpy(fd.GetArray("TimeValue"))[0] if fd.GetArray("TimeValue") else None
    return out.GetNumberOfPoints(), out.GetNumberOfCells(), arrays, time


def test_export_vtk_frames_and_collection(run_folder, tmp_path):
    r = 2
    files = export_vtk(run_folder, tmp_path / "vtk", every=2, resolution=r)
    pvd = files[-1]
    assert pvd.name == "run.pvd" and files[-2].name == "walls.vtp"
    sets = ET.parse(pvd).getroot().find("Collection").findall("DataSet")
    vtps = files[:-2]
    assert [pvd.parent / s.get("file") for s in sets] == vtps

    expected = []
    for stage in ("01_packing", "02_discharge"):
        traj = _trajectory(run_folder, stage)
        frames = list(range(0, len(traj["time"]), 2))
        frames += [] if frames[-1] == len(traj["time"]) - 1 else [len(traj["time"]) - 1]
        expected += [(traj, k) for k in frames]
    assert len(sets) == len(expected)
    times = [float(s.get("timestep")) for s in sets]
    assert times == sorted(times)
    for s, vtp, (traj, k) in zip(sets, vtps, expected):
        assert float(s.get("timestep")) == traj["time"][k]
        active = np.flatnonzero(traj["status"][k] == ACTIVE)
        n_points, n_cells, arrays, time = _read_vtp(vtp)
        assert time == traj["time"][k]
        assert n_points == active.size * (24 * r * r + 2) and n_cells == active.size * 48 * r * r
        ids = arrays["particle_id"]
        assert sorted(np.unique(ids)) == list(active)
        np.testing.assert_allclose(arrays["velocity"], traj["vel"][k][ids])
        np.testing.assert_allclose(arrays["speed"], np.linalg.norm(traj["vel"][k][ids], axis=1))
        np.testing.assert_allclose(arrays["height_z"], traj["pos"][k][ids, 2])
        assert arrays["Normals"].shape == (n_points, 3)
    assert _read_vtp(files[-2])[1] > 0  # the walls
    assert not list((tmp_path / "vtk").rglob(".*.tmp"))


def test_export_one_stage_default_folder(run_folder):
    files = export_vtk(run_folder, stage="discharge", resolution=1)
    assert files[-1] == run_folder / "vtk" / "02_discharge.pvd"
    n = len(_trajectory(run_folder, "02_discharge")["time"])
    assert len(list(ET.parse(files[-1]).getroot().iter("DataSet"))) == n


@pytest.mark.parametrize("kwargs, option", [
    (dict(every=0), "every"),
    (dict(stage="nope"), "stage"),
    (dict(resolution=1.5), "resolution"),
])
def test_export_errors(run_folder, tmp_path, kwargs, option):
    with pytest.raises(ReportError) as err:
        export_vtk(run_folder, tmp_path, **kwargs)
    assert str(err.value).startswith(option)


def test_cli_render_and_export(run_folder, tmp_path):
    from typer.testing import CliRunner

    from polysq_cli.cli import app

    runner = CliRunner()
    out = tmp_path / "bed.png"
    result = runner.invoke(app, ["render", str(run_folder), "--stage", "discharge", "-o",
                                 str(out), "--resolution", "2"])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 0
    result = runner.invoke(app, ["render", str(run_folder), "--view", "top"])
    assert result.exit_code == 2 and "view" in result.output
    result = runner.invoke(app, ["export", str(run_folder), "--format", "vtk", "-o",
                                 str(tmp_path / "vtk"), "--every", "4", "--resolution", "1"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "vtk" / "run.pvd").exists()
    result = runner.invoke(app, ["export", str(run_folder), "--format", "stl"])
    assert result.exit_code == 2 and "--format" in result.output
