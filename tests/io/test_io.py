"""Checkpoints, trajectory.h5 and series.csv (DESIGN.md §5): bit-exact restore and resume,
refusal of foreign or damaged files, the previous checkpoint as fallback, and resumed writers
that produce exactly what an uninterrupted run writes."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pandas as pd
import pytest

from polysq_cli.engine.scene import ContactState, MaterialSpec, Planes, Scene
from polysq_cli.engine.step import advance, prime
from polysq_cli.io import (SeriesWriter, TrajectoryWriter, checkpoint_info, latest_checkpoint,
                           load_checkpoint, read_trajectory, save_checkpoint)
from polysq_cli.io import checkpoint as ckpt_module
from polysq_cli.kernels.constants import H_GAUGE, H_SEP, N_HIST
from polysq_cli.shapes import Shape
from polysq_cli.state.particles import DISCHARGED, WAITING
from polysq_cli.state.walls import WallMesh, Walls

HASH = "0123abcd" + "e" * 56
STAGE = "packing"
N = 20


# ------------------------------------------------------------------------------ a small scene
def side_walls() -> Walls:
    """Two vertical walls: 'left' at x = -7.5 mm facing +x, 'gate' at x = +7.5 mm facing -x."""
    def wall(name, x, sign):
        v = np.array([(x, y, z) for z in (0.0, 0.02) for y in (-0.01, 0.01)])
        tris = np.array([(0, 1, 3), (0, 3, 2)] if sign > 0 else [(0, 3, 1), (0, 2, 3)])
        return WallMesh(name, v, tris)
    return Walls.concatenate([wall("left", -0.0075, 1), wall("gate", 0.0075, -1)])


def build(n: int = N) -> Scene:
    scene = Scene.build([Shape.preset("pebble", d_eq=0.005)],
                        [MaterialSpec(2500.0, 5e8, 0.25, 0.3, 0.0, 0.3, restitution=0.5)], n,
                        dt=1e-6, planes=Planes.of([0, 0, 0], [0, 0, 1]))
    scene.walls = side_walls()
    return scene


def running_scene() -> Scene:
    """18 pebbles in a jostling cluster on the floor between the walls, one waiting, one
    discharged; run until contacts, histories and neighbour-list rebuilds are non-trivial and
    the gate is open."""
    rng = np.random.default_rng(3)
    scene = build()
    k = 0
    for iz in range(2):
        for iy in range(3):
            for ix in range(3):
                scene.place(k, (-0.005 + 0.005 * ix, -0.005 + 0.005 * iy, 0.0035 + 0.0055 * iz),
                            rng.normal(size=4), vel=rng.normal(scale=0.3, size=3),
                            omega=rng.normal(scale=50.0, size=3))
                k += 1
    scene.place(18, (0.0, 0.0, 0.02), (1, 0, 0, 0))
    scene.particles.status[18] = WAITING
    scene.place(19, (0.0, 0.0, 0.03), (1, 0, 0, 0))
    scene.particles.status[19] = DISCHARGED
    prime(scene)
    advance(scene, 120)
    scene.walls.set_active("gate", False)
    advance(scene, 60)
    c = scene.contacts
    assert c.pair_i.size and c.wall_p.size and c.mesh_p.size and c.rebuilds > 2
    assert np.any(c.hist[:, :3] != 0.0) and np.any(c.mesh_hist[:, :3] != 0.0)
    return scene


def same(a, b) -> bool:
    """Bit-for-bit equality of two arrays (dtype, shape and bytes) or two other values."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    return type(a) is type(b) and a == b


def assert_same_state(a: Scene, b: Scene) -> None:
    for name, arr in a.particles.arrays().items():
        assert same(arr, getattr(b.particles, name)), f"particles.{name}"
    for f in dataclasses.fields(ContactState):
        x, y = getattr(a.contacts, f.name), getattr(b.contacts, f.name)
        assert (x is None and y is None) or same(x, y), f"contacts.{f.name}"
    for f in dataclasses.fields(Planes):
        assert same(getattr(a.planes, f.name), getattr(b.planes, f.name)), f"planes.{f.name}"
    for name in ("active", "edge_convex", "vertex_convex", "edge_owner", "vertex_owner"):
        assert same(getattr(a.walls, name), getattr(b.walls, name)), f"walls.{name}"
    for name in ("time", "step", "dt", "skin"):
        assert same(getattr(a, name), getattr(b, name)), name
    for name in ("gravity", "origin", "rot", "wall_force"):
        assert same(getattr(a, name), getattr(b, name)), name


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A running scene, its generator (already used), and its checkpoint file."""
    folder = tmp_path_factory.mktemp("ckpt")
    scene = running_scene()
    rng = np.random.default_rng(12345)
    rng.random(7)
    rng.integers(0, 10, size=3)
    path = folder / "checkpoint.h5"
    counters = {"next_insert_time": 0.00025, "discharged_mass": np.float64(1.25e-4),
                "batches": np.int64(3), "history": [0.1, 0.2], "label": "bed"}
    save_checkpoint(path, scene, config_hash=HASH, stage=STAGE, rng=rng, counters=counters)
    return scene, rng, path


def loaded(path):
    fresh = build()
    rng, counters = load_checkpoint(path, fresh, config_hash=HASH, stage=STAGE)
    return fresh, rng, counters


# ------------------------------------------------------------------------------ checkpoints
def test_checkpoint_restores_every_array_bit_for_bit(saved):
    scene, _, path = saved
    fresh, _, counters = loaded(path)
    assert not fresh.walls.active[1]  # the gate was opened in the run
    assert_same_state(scene, fresh)
    assert counters == {"next_insert_time": 0.00025, "discharged_mass": 1.25e-4, "batches": 3,
                        "history": [0.1, 0.2], "label": "bed"}
    info = checkpoint_info(path)
    assert info["config_hash"] == HASH and info["stage"] == STAGE
    assert info["step"] == scene.step and info["n_particles"] == N and info["created"]
    with h5py.File(path) as f:  # arrays carry checksums
        assert f["particles/pos"].fletcher32


def test_restored_scene_continues_exactly_like_the_original(saved, tmp_path):
    scene, _, path = saved
    original = running_scene()  # the fixture's scene is shared: continue a twin of it
    assert_same_state(scene, original)
    fresh, _, _ = loaded(path)
    advance(original, 300)
    advance(fresh, 300)
    assert original.contacts.rebuilds > scene.contacts.rebuilds  # the list was rebuilt since
    assert_same_state(original, fresh)


def test_random_generator_round_trip(saved):
    _, rng, path = saved
    expected = np.random.Generator(type(rng.bit_generator)())
    expected.bit_generator.state = rng.bit_generator.state
    _, restored, _ = loaded(path)
    assert isinstance(restored.bit_generator, np.random.PCG64)
    assert restored.bit_generator.state == rng.bit_generator.state
    assert same(restored.random(6), expected.random(6))
    assert same(restored.integers(0, 1 << 62, size=4), expected.integers(0, 1 << 62, size=4))
    assert same(restored.normal(size=3), expected.normal(size=3))


def _refused(path, scene=None, config_hash=HASH, stage=STAGE) -> str:
    scene = build() if scene is None else scene
    with pytest.raises(ValueError) as info:
        load_checkpoint(path, scene, config_hash=config_hash, stage=stage)
    msg = str(info.value)
    assert str(path) in msg and "\n" not in msg, msg
    return msg


def test_refuses_another_config_or_stage(saved):
    path = saved[2]
    msg = _refused(path, config_hash="feedbeef" + "0" * 56)
    assert msg == f"checkpoint {path} belongs to config 0123abcd, this run is feedbeef"
    assert "belongs to stage 'packing', this run is 'discharge'" in _refused(path,
                                                                             stage="discharge")


def test_refuses_foreign_damaged_and_mismatched_files(saved, tmp_path):
    path = saved[2]
    text = tmp_path / "notes.h5"
    text.write_text("not a checkpoint\n")
    assert "not an HDF5 file" in _refused(text)

    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    assert "not a polysq checkpoint" in _refused(foreign)

    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    victim = build()
    before = build()
    _refused(truncated, victim)
    assert_same_state(victim, before)  # a refused checkpoint leaves the scene alone

    damaged = tmp_path / "damaged.h5"
    shutil.copy(path, damaged)
    with h5py.File(damaged) as f:
        chunk = f["particles/pos"].id.get_chunk_info(0)  # checksummed: chunked
        offset, size = chunk.byte_offset, chunk.size
    assert size > 8
    with open(damaged, "r+b") as fh:
        fh.seek(offset + 5)
        byte = fh.read(1)
        fh.seek(offset + 5)
        fh.write(bytes([byte[0] ^ 0xFF]))
    _refused(damaged)

    versioned = tmp_path / "v99.h5"
    shutil.copy(path, versioned)
    with h5py.File(versioned, "r+") as f:
        f.attrs["format_version"] = 99
    assert "format version 99" in _refused(versioned)

    assert "holds 20 particles, this scene has 21" in _refused(path, build(21))

    no_walls = build()
    no_walls.walls = None
    assert "mesh walls" in _refused(path, no_walls)

    assert "does not exist" in _refused(tmp_path / "missing.h5")


def _older(path, tmp_path, version, columns, dropped=()):
    """A copy of checkpoint ``path`` written as format ``version`` would have been: its
    contact histories cut to ``columns`` and the ``dropped`` contact arrays removed."""
    old = tmp_path / f"v{version}.h5"
    shutil.copy(path, old)
    with h5py.File(old, "r+") as f:
        f.attrs["format_version"] = version
        for name in ("hist", "wall_hist", "mesh_hist"):
            arr = f[f"contacts/{name}"][()]
            del f[f"contacts/{name}"]
            f[f"contacts/{name}"] = arr[:, :columns]
        for name in dropped:
            del f[f"contacts/{name}"]
    return old


def test_a_version_3_checkpoint_loads_without_warm_gauges(saved, tmp_path):
    """Version 3 (before the warm-start gauge): 13 history columns. It loads with an empty
    14th column (the first roots of a warm general solve then come from pow) and the rest as
    saved, and the run goes on."""
    scene, _, path = saved
    fresh, _, _ = loaded(_older(path, tmp_path, 3, 13))
    c = fresh.contacts
    assert c.hist.shape[1] == N_HIST == 14 and not c.hist[:, H_GAUGE].any()
    assert same(c.hist[:, :13], scene.contacts.hist[:, :13])
    advance(fresh, 20)
    assert np.isfinite(fresh.particles.pos).all()


def test_a_version_2_checkpoint_loads_without_certificates(saved, tmp_path):
    """Version 2 (before the separation certificates): 12 history columns and no paths. It
    loads with empty columns from the 13th on and untracked paths, and the run goes on."""
    scene, _, path = saved
    assert scene.contacts.path is not None and (scene.contacts.hist[:, H_SEP] > 0).any()
    fresh, _, _ = loaded(_older(path, tmp_path, 2, 12, ("path", "path_origin", "path_rot")))
    c = fresh.contacts
    assert c.path is None and c.hist.shape[1] == N_HIST and not c.hist[:, H_SEP].any()
    assert same(c.hist[:, :12], scene.contacts.hist[:, :12])
    advance(fresh, 20)
    assert np.isfinite(fresh.particles.pos).all() and fresh.contacts.path is not None


def test_previous_checkpoint_is_kept_and_used_when_the_current_is_damaged(tmp_path):
    scene = running_scene()
    rng = np.random.default_rng(1)
    path = tmp_path / "checkpoint.h5"
    prev = tmp_path / "checkpoint.h5.prev"
    save_checkpoint(path, scene, config_hash=HASH, stage=STAGE, rng=rng, counters={"k": 1})
    assert not prev.exists()
    first_step = scene.step
    advance(scene, 20)
    save_checkpoint(path, scene, config_hash=HASH, stage=STAGE, rng=rng, counters={"k": 2})
    assert checkpoint_info(prev)["step"] == first_step
    assert checkpoint_info(path)["step"] == scene.step
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.h5", "checkpoint.h5.prev"]

    reports = []
    assert latest_checkpoint(tmp_path, report=reports.append) == path and not reports

    path.write_bytes(path.read_bytes()[:1000])  # torn write of the current file
    chosen = latest_checkpoint(tmp_path, report=reports.append)
    assert chosen == prev
    assert len(reports) == 1 and str(path) in reports[0] and str(prev) in reports[0]
    fresh = build()
    _, counters = load_checkpoint(chosen, fresh, config_hash=HASH, stage=STAGE)
    assert counters == {"k": 1} and fresh.step == first_step

    path.unlink()
    assert latest_checkpoint(tmp_path, report=reports.append) == prev
    prev.write_text("garbage")
    assert latest_checkpoint(tmp_path, report=reports.append) is None
    assert latest_checkpoint(tmp_path / "nothing", report=reports.append) is None


def test_a_failed_save_leaves_the_current_checkpoint(tmp_path, monkeypatch):
    scene = running_scene()
    rng = np.random.default_rng(1)
    path = tmp_path / "checkpoint.h5"
    save_checkpoint(path, scene, config_hash=HASH, stage=STAGE, rng=rng, counters={})
    good = path.read_bytes()
    with pytest.raises(TypeError, match="JSON"):
        save_checkpoint(path, scene, config_hash=HASH, stage=STAGE, rng=rng,
                        counters={"bad": object()})

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")
    monkeypatch.setattr(ckpt_module, "_write", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        save_checkpoint(path, scene, config_hash=HASH, stage=STAGE, rng=rng, counters={})
    assert path.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.h5"]  # no temp, no .prev


# ------------------------------------------------------------------------------ trajectory
def frames(count, n=5, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        q = rng.normal(size=(n, 4))
        out.append(((k + 1) * 250 * 1e-6, rng.normal(size=(n, 3)),
                    q / np.linalg.norm(q, axis=1, keepdims=True), rng.normal(size=(n, 3)),
                    rng.normal(size=(n, 3)), rng.integers(0, 3, size=n)))
    return out


STATIC = {"shape_id": np.array([0, 0, 1, 1, 0]), "mass": np.linspace(1e-4, 2e-4, 5),
          "species": np.array(["a", "a", "b", "b", "a"])}


def test_trajectory_append_and_read(tmp_path):
    path = tmp_path / "trajectory.h5"
    data = frames(6)
    with TrajectoryWriter(path, STATIC, 5) as w:
        for fr in data:
            w.append(*fr)
        assert w.frames == 6
        with pytest.raises(ValueError, match="does not follow"):
            w.append(*data[2])
        with pytest.raises(ValueError, match="shape"):
            w.append(1.0, np.zeros((4, 3)), *data[0][2:])
    t = read_trajectory(path)
    assert same(t["time"], np.array([fr[0] for fr in data]))
    for k, name in enumerate(("pos", "quat", "vel", "omega")):
        assert same(t[name], np.stack([fr[k + 1] for fr in data]))
    assert t["status"].dtype == np.int8 and same(t["status"],
                                                 np.stack([fr[5] for fr in data]).astype(np.int8))
    assert same(t["static"]["mass"], STATIC["mass"])
    assert list(t["static"]["species"]) == list(STATIC["species"])
    a = t["attrs"]
    assert (a["units_length"], a["units_velocity"], a["units_angular_velocity"],
            a["units_time"]) == ("m", "m/s", "rad/s", "s")
    assert "principal -> world" in a["quat_frame"] and a["pos_reference"] == "mass centre"
    assert a["n_particles"] == 5
    with h5py.File(path) as f:
        for name, tail, units in (("pos", (3,), "m"), ("quat", (4,), "1"),
                                  ("vel", (3,), "m/s"), ("omega", (3,), "rad/s"),
                                  ("status", (), "code")):
            ds = f["frames"][name]
            assert ds.compression == "gzip" and ds.compression_opts == 4 and ds.shuffle
            assert ds.chunks == (1, 5) + tail and ds.maxshape == (None, 5) + tail
            assert ds.attrs["units"] == units
        assert f["frames/time"].compression == "gzip" and f["frames/time"].attrs["units"] == "s"


def _datasets(path):
    with h5py.File(path) as f:
        out = {}
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()])
                     if isinstance(obj, h5py.Dataset) else None)
        return out, dict(f["frames/pos"].attrs), f["frames/pos"].chunks


def test_resumed_trajectory_equals_an_uninterrupted_one(tmp_path):
    data = frames(10)
    full, cut = tmp_path / "full.h5", tmp_path / "cut.h5"
    with TrajectoryWriter(full, STATIC, 5) as w:
        for fr in data:
            w.append(*fr)
    with TrajectoryWriter(cut, STATIC, 5) as w:
        for fr in data[:8]:  # frames 6, 7 come after the checkpoint at frame 5's time
            w.append(*fr)
    with pytest.raises(ValueError, match="holds 5 particles"):
        TrajectoryWriter.resume(cut, 6, data[5][0])
    with TrajectoryWriter.resume(cut, 5, up_to_time=data[5][0]) as w:
        assert w.frames == 6
        for fr in data[6:]:
            w.append(*fr)
    (a, attrs_a, chunks_a), (b, attrs_b, chunks_b) = _datasets(full), _datasets(cut)
    assert a.keys() == b.keys() and attrs_a == attrs_b and chunks_a == chunks_b
    for key in a:
        if a[key].dtype.kind == "O":
            assert list(a[key]) == list(b[key])
        else:
            assert same(a[key], b[key]), key
    with pytest.raises(ValueError, match="does not exist"):
        TrajectoryWriter.resume(tmp_path / "none.h5", 5, 1.0)


def test_trajectory_survives_a_killed_writer(tmp_path):
    path = tmp_path / "trajectory.h5"
    script = f"""
import os, numpy as np
from polysq_cli.io import TrajectoryWriter
w = TrajectoryWriter({str(path)!r}, {{"mass": np.ones(3)}}, 3)
for k in range(4):
    w.append(k * 0.5, np.full((3, 3), k), np.tile([1.0, 0, 0, 0], (3, 1)), np.zeros((3, 3)),
             np.zeros((3, 3)), np.zeros(3))
os._exit(1)  # no close: as if killed
"""
    subprocess.run([sys.executable, "-c", script], check=False, timeout=60)
    with TrajectoryWriter.resume(path, 3, up_to_time=1.0) as w:
        assert w.frames == 3
        w.append(1.25, np.full((3, 3), 9.0), np.tile([1.0, 0, 0, 0], (3, 1)), np.zeros((3, 3)),
                 np.zeros((3, 3)), np.zeros(3))
    t = read_trajectory(path)
    assert list(t["time"]) == [0.0, 0.5, 1.0, 1.25] and t["pos"][3, 0, 0] == 9.0


# ------------------------------------------------------------------------------ series
COLUMNS = ["time_s", "step", "kinetic_energy_J", "contacts", "rebuilt", "note", "max_overlap"]


def rows(count):
    dt = 1e-6
    for k in range(count):
        step = 137 * (k + 1)
        yield {"time_s": step * dt, "step": step, "kinetic_energy_J": np.float64(1.0 / (k + 3)),
               "contacts": np.int64(k % 7), "rebuilt": k % 3 == 0,
               "note": "a, b" if k == 4 else "", "max_overlap": float("nan") if k == 2 else
               0.1 * k}


def test_series_resume_is_byte_identical(tmp_path):
    full, cut = tmp_path / "full.csv", tmp_path / "cut.csv"
    data = list(rows(100))
    with SeriesWriter(full, COLUMNS, flush_every=7) as w:
        for k, row in enumerate(data):
            w.append(row) if k % 2 else w.append_row([row[c] for c in COLUMNS])
    w = SeriesWriter(cut, COLUMNS)
    for row in data[:70]:
        w.append(row)
    w.flush()
    with open(cut, "a") as torn:  # killed in the middle of a line
        torn.write("0.0095,95,0.1")
    with pytest.raises(ValueError, match="columns"):
        SeriesWriter.resume(cut, COLUMNS[:-1], 1.0)
    with SeriesWriter.resume(cut, COLUMNS, up_to_time=data[49]["time_s"]) as w2:
        for row in data[50:]:
            w2.append(row)
    w.close()  # the interrupted writer's handle: nothing pending
    assert cut.read_bytes() == full.read_bytes()

    df = pd.read_csv(full)
    assert list(df.columns) == COLUMNS and len(df) == 100
    assert df["time_s"].tolist() == [r["time_s"] for r in data]  # exact round trip
    assert df["kinetic_energy_J"].tolist() == [float(r["kinetic_energy_J"]) for r in data]
    assert np.isnan(df["max_overlap"][2]) and df["note"][4] == "a, b"
    assert df["rebuilt"].dtype == bool


def test_series_row_checks_and_fresh_resume(tmp_path):
    path = tmp_path / "series.csv"
    with SeriesWriter(path, ["time_s", "x"]) as w:
        with pytest.raises(ValueError, match="lacks"):
            w.append({"time_s": 0.0})
        with pytest.raises(ValueError, match="unknown"):
            w.append({"time_s": 0.0, "x": 1, "y": 2})
        with pytest.raises(ValueError, match="values"):
            w.append_row([0.0])
    missing = tmp_path / "new.csv"
    with SeriesWriter.resume(missing, ["time_s", "x"], up_to_time=1.0) as w:
        w.append_row([0.5, 1])
    assert missing.read_text() == "time_s,x\n0.5,1\n"
