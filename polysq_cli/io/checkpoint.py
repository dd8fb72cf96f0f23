"""Checkpoints: the whole mutable state of a scene in one HDF5 file (DESIGN.md §5).

Contract
--------
``save_checkpoint`` writes everything a stage needs to continue bit for bit: every array of
``scene.particles``, every field of ``scene.contacts`` (the neighbour list, its reference
positions and all contact histories), ``time``, ``step``, ``dt``, ``skin``, ``gravity``, the
derived pose buffers (``origin``, ``rot``) and ``wall_force`` when present, the plane arrays,
``scene.walls.active`` (the only wall field a run changes; the rest is rebuilt from the config),
the RNG bit-generator state and the stage's own trigger counters. Shapes, materials and the
contact table are not stored: they come from the config, which the config hash pins.

Layout (format ``polysq-checkpoint``, version ``FORMAT_VERSION``)::

    /            attrs: format, format_version, config_hash, stage, created (UTC, ISO 8601),
                        program, n_particles, time, step, dt, skin, rng_state (JSON),
                        counters (JSON)
    /scene       gravity (3,); origin (N, 3), rot (N, 9), wall_force (W, 3) when not None
    /particles   one dataset per ``Particles`` field
    /contacts    one dataset per array field; attrs: none_fields (JSON list of the fields that
                 were None), one attribute per int field (``rebuilds``)
    /planes      one dataset per ``Planes`` field
    /walls       active (W,) bool, attr names (JSON list); only when ``scene.walls`` is set

Non-empty datasets carry Fletcher-32 checksums and the file uses the latest HDF5 format (metadata
checksums), so damage is detected on reading rather than restored silently.

Writing is atomic: a temporary file in the same folder, fsync, the current checkpoint kept as
``<name>.prev`` (a hard link where the file system allows, so ``<name>`` never disappears), then
``os.replace``. ``load_checkpoint`` reads and checks the whole file before it touches the scene,
so a refused checkpoint leaves the scene as it was.
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import h5py
import numpy as np

from polysq_cli import __version__
from polysq_cli.io.durable import fsync_dir, fsync_file, temporary_name
from polysq_cli.engine.scene import ContactState, Planes, Scene
from polysq_cli.kernels.constants import N_HIST

FORMAT = "polysq-checkpoint"
# 2: contact histories have N_HIST = 12 columns (rolling spring); 3: 13 columns (separation
# certificate) and the particles' paths (path, path_origin, path_rot); 4: 14 columns (the
# warm start's gauge).
FORMAT_VERSION = 4
#: File name of a stage's checkpoint (DESIGN.md §5 run layout).
CHECKPOINT_NAME = "checkpoint.h5"
PREV_SUFFIX = ".prev"

# Contact arrays whose first axis is the particle count; the rest have a free first axis.
_PER_PARTICLE_CONTACTS = {"origin_at_build": ((3,), np.float64),
                          "active_at_build": ((), np.bool_),
                          "path": ((), np.float64), "path_origin": ((3,), np.float64),
                          "path_rot": ((9,), np.float64)}
# Contact arrays that must have the same length (one row per candidate pair / contact).
_CONTACT_GROUPS = (("pair_i", "pair_j", "pair_class", "hist"),
                   ("wall_p", "wall_w", "wall_hist"),
                   ("mesh_p", "mesh_key", "mesh_hist"))


# ---------------------------------------------------------------------------------- saving
def save_checkpoint(path, scene: Scene, *, config_hash: str, stage: str,
                    rng: np.random.Generator, counters: dict) -> Path:
    """Write the checkpoint of ``scene`` to ``path`` atomically; returns the path.

    ``counters`` is the stage's own JSON-serialisable state (next insertion time, discharged
    mass so far, ...); numpy scalars and arrays in it are converted losslessly (arrays become
    lists). The previous file at ``path``, if any, is kept as ``<path>.prev``.
    """
    path = Path(path)
    try:
        counters_json = json.dumps(counters, default=_json_default, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"checkpoint counters are not JSON-serialisable: {exc}") from None
    rng_json = json.dumps(rng.bit_generator.state, default=_json_default)

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    try:
        with h5py.File(tmp, "w", libver="latest") as f:
            _write(f, scene, config_hash=config_hash, stage=stage, rng_json=rng_json,
                   counters_json=counters_json)
        fsync_file(tmp)
        if path.exists():
            _keep_previous(path)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return path


def _write(f: h5py.File, scene: Scene, *, config_hash, stage, rng_json, counters_json) -> None:
    p = scene.particles
    a = f.attrs
    a["format"] = FORMAT
    a["format_version"] = FORMAT_VERSION
    a["config_hash"] = str(config_hash)
    a["stage"] = str(stage)
    a["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    a["program"] = f"polysq {__version__}"
    a["n_particles"] = int(p.n)
    a["time"] = float(scene.time)
    a["step"] = int(scene.step)
    a["dt"] = float(scene.dt)
    a["skin"] = float(scene.skin)
    a["rng_state"] = rng_json
    a["counters"] = counters_json

    g = f.create_group("scene")
    _put(g, "gravity", np.asarray(scene.gravity, np.float64))
    for name in ("origin", "rot", "wall_force"):
        value = getattr(scene, name)
        if value is not None:
            _put(g, name, value)

    g = f.create_group("particles")
    for name, arr in p.arrays().items():
        _put(g, name, arr)

    g = f.create_group("contacts")
    none_fields = []
    for fld in dataclasses.fields(ContactState):
        value = getattr(scene.contacts, fld.name)
        if value is None:
            none_fields.append(fld.name)
        elif isinstance(value, np.ndarray):
            _put(g, fld.name, value)
        elif isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            g.attrs[fld.name] = int(value)
        else:
            raise TypeError(f"contacts.{fld.name}: cannot checkpoint a {type(value).__name__}")
    g.attrs["none_fields"] = json.dumps(none_fields)

    g = f.create_group("planes")
    for fld in dataclasses.fields(Planes):
        _put(g, fld.name, getattr(scene.planes, fld.name))

    if scene.walls is not None:
        g = f.create_group("walls")
        _put(g, "active", np.asarray(scene.walls.active, np.bool_))
        g.attrs["names"] = json.dumps(list(scene.walls.names))


def _put(group: h5py.Group, name: str, arr) -> None:
    arr = np.ascontiguousarray(arr)
    if arr.size:
        group.create_dataset(name, data=arr, fletcher32=True)
    else:
        group.create_dataset(name, data=arr)


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _keep_previous(path: Path) -> None:
    prev = path.with_name(path.name + PREV_SUFFIX)
    prev.unlink(missing_ok=True)
    try:
        os.link(path, prev)  # path stays in place until os.replace swaps the new file in
    except OSError:
        os.replace(path, prev)


# ---------------------------------------------------------------------------------- loading
@dataclasses.dataclass
class _Stored:
    attrs: dict
    data: dict          # "group/name" -> ndarray
    group_attrs: dict   # "group" -> dict


def _one_line(exc: BaseException) -> str:
    raw = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
    text = str(raw).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _read(path: Path) -> _Stored:
    """Every attribute and dataset of a checkpoint file; ValueError naming the file when it is
    missing, not HDF5, damaged or not a checkpoint of this format version."""
    if not path.is_file():
        raise ValueError(f"checkpoint {path} does not exist")
    try:
        if not h5py.is_hdf5(path):
            raise ValueError(f"checkpoint {path} is not an HDF5 file")
        with h5py.File(path, "r") as f:
            attrs = {k: _attr(v) for k, v in f.attrs.items()}
            if attrs.get("format") != FORMAT:
                raise ValueError(f"checkpoint {path} is not a polysq checkpoint "
                                 f"(format {attrs.get('format')!r})")
            if attrs.get("format_version") not in (2, 3, FORMAT_VERSION):
                raise ValueError(f"checkpoint {path} has format version "
                                 f"{attrs.get('format_version')}, this program reads versions "
                                 f"2 to {FORMAT_VERSION}")
            data, group_attrs = {}, {}
            for gname, group in f.items():
                if not isinstance(group, h5py.Group):
                    raise ValueError(f"checkpoint {path}: unexpected top-level object {gname!r}")
                group_attrs[gname] = {k: _attr(v) for k, v in group.attrs.items()}
                for dname, ds in group.items():
                    data[f"{gname}/{dname}"] = ds[()]  # reads all: checksums are verified
        for key in ("config_hash", "stage", "n_particles", "time", "step", "dt", "skin",
                    "rng_state", "counters"):
            if key not in attrs:
                raise ValueError(f"checkpoint {path} lacks the attribute {key!r}")
        attrs["rng_state"] = json.loads(attrs["rng_state"])
        attrs["counters"] = json.loads(attrs["counters"])
        for g in group_attrs.values():
            for k in ("none_fields", "names"):
                if k in g:
                    g[k] = json.loads(g[k])
        if attrs["format_version"] == 2:
            _upgrade_from_2(data, group_attrs)
        if attrs["format_version"] in (2, 3):
            _widen_histories(data, 13)
    except ValueError as exc:
        if str(exc).startswith(f"checkpoint {path}"):
            raise
        raise ValueError(f"checkpoint {path} is damaged: {_one_line(exc)}") from None
    except (OSError, KeyError, RuntimeError, TypeError) as exc:
        raise ValueError(f"checkpoint {path} cannot be read (truncated or damaged?): "
                         f"{_one_line(exc)}") from None
    return _Stored(attrs, data, group_attrs)


def _widen_histories(data: dict, columns: int) -> None:
    """Histories of ``columns`` columns (an older version) widened to N_HIST with zeros: no
    separation certificate (version 2), no warm-start gauge (versions 2 and 3)."""
    for name in ("hist", "wall_hist", "mesh_hist"):
        key = f"contacts/{name}"
        arr = data.get(key)
        if arr is not None and arr.ndim == 2 and arr.shape[1] == columns:
            data[key] = np.concatenate([arr, np.zeros((arr.shape[0], N_HIST - columns))],
                                       axis=1)


def _upgrade_from_2(data: dict, group_attrs: dict) -> None:
    """Version 2 had no separation certificates and no paths (tracked afresh after loading);
    its 12-column histories are widened (``_widen_histories``)."""
    _widen_histories(data, 12)
    contacts = group_attrs.setdefault("contacts", {})
    contacts["none_fields"] = list(contacts.get("none_fields", [])) + [
        "path", "path_origin", "path_rot"]


def _attr(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _shape_text(shape, dtype) -> str:
    return f"{tuple(shape)} {np.dtype(dtype).name}"


def _plan(path: Path, st: _Stored, scene: Scene) -> list[Callable[[], None]]:
    """Check the stored arrays against the scene; the assignments to make, in order."""
    n = scene.particles.n
    if st.attrs["n_particles"] != n:
        raise ValueError(f"checkpoint {path} holds {st.attrs['n_particles']} particles, "
                         f"this scene has {n}")
    data = dict(st.data)
    has_walls = "walls/active" in data
    if has_walls != (scene.walls is not None):
        raise ValueError(f"checkpoint {path} {'has' if has_walls else 'has no'} mesh walls, "
                         f"this scene {'has none' if has_walls else 'has'}")
    actions: list[Callable[[], None]] = []

    def take(key, shape, dtype):
        if key not in data:
            raise ValueError(f"checkpoint {path} lacks {key}")
        arr = data.pop(key)
        if arr.shape != tuple(shape) or arr.dtype != np.dtype(dtype):
            raise ValueError(f"checkpoint {path}: {key} is {_shape_text(arr.shape, arr.dtype)}, "
                             f"this scene needs {_shape_text(shape, dtype)}")
        return arr

    def take_free(key, tail, dtype):
        if key not in data:
            raise ValueError(f"checkpoint {path} lacks {key}")
        arr = data[key]
        if arr.ndim >= 1:
            return take(key, (arr.shape[0],) + tuple(tail), dtype)
        return take(key, (0,) + tuple(tail), dtype)  # reports the mismatch

    def copy_into(target: np.ndarray, arr: np.ndarray):
        actions.append(lambda: np.copyto(target, arr))

    def set_attr(obj, name, value):
        actions.append(lambda: setattr(obj, name, value))

    # scene scalars and buffers
    gravity = take("scene/gravity", (3,), np.float64)
    actions.append(lambda: setattr(scene, "gravity", gravity.copy()))
    for name, tail in (("origin", (3,)), ("rot", (9,))):
        key = f"scene/{name}"
        set_attr(scene, name, take(key, (n,) + tail, np.float64) if key in data else None)
    if "scene/wall_force" in data:
        if scene.walls is None:
            raise ValueError(f"checkpoint {path} has wall forces, this scene has no walls")
        set_attr(scene, "wall_force",
                 take("scene/wall_force", (len(scene.walls.names), 3), np.float64))
    else:
        set_attr(scene, "wall_force", None)

    # particles: copied into the existing arrays
    for name, target in scene.particles.arrays().items():
        copy_into(target, take(f"particles/{name}", target.shape, target.dtype))

    # contacts: replaced (their lengths change during a run)
    cattrs = st.group_attrs.get("contacts", {})
    none_fields = set(cattrs.get("none_fields", []))
    default = ContactState()
    lengths: dict[str, int] = {}
    c = scene.contacts
    for fld in dataclasses.fields(ContactState):
        key = f"contacts/{fld.name}"
        ref = getattr(default, fld.name)
        if key in data:
            if fld.name in _PER_PARTICLE_CONTACTS:
                tail, dtype = _PER_PARTICLE_CONTACTS[fld.name]
                arr = take(key, (n,) + tail, dtype)
            elif isinstance(ref, np.ndarray):
                arr = take_free(key, ref.shape[1:], ref.dtype)
                lengths[fld.name] = arr.shape[0]
            else:
                raise ValueError(f"checkpoint {path}: {key} should not be an array")
            set_attr(c, fld.name, arr)
        elif fld.name in cattrs:
            if isinstance(ref, np.ndarray) or ref is None:
                raise ValueError(f"checkpoint {path}: {key} should be an array")
            set_attr(c, fld.name, type(ref)(cattrs[fld.name]))
        elif fld.name in none_fields:
            set_attr(c, fld.name, None)
        else:
            raise ValueError(f"checkpoint {path} lacks {key}")
    for group in _CONTACT_GROUPS:
        sizes = {name: lengths[name] for name in group if name in lengths}
        if len(set(sizes.values())) > 1:
            raise ValueError(f"checkpoint {path}: contact arrays of different lengths: "
                             + ", ".join(f"{k} {v}" for k, v in sizes.items()))

    # planes: same case, same planes; copied in place
    for fld in dataclasses.fields(Planes):
        target = getattr(scene.planes, fld.name)
        copy_into(target, take(f"planes/{fld.name}", target.shape, target.dtype))

    # walls: only the active flags, then the feature flags are recomputed
    if has_walls:
        names = st.group_attrs.get("walls", {}).get("names")
        if names is not None and list(names) != list(scene.walls.names):
            raise ValueError(f"checkpoint {path} has walls {', '.join(names)}, this scene has "
                             f"{', '.join(scene.walls.names)}")
        walls = scene.walls
        active = take("walls/active", np.shape(walls.active), np.bool_)

        def restore_walls():
            np.copyto(walls.active, active)
            walls.refresh_features()
        actions.append(restore_walls)

    if data:
        raise ValueError(f"checkpoint {path} holds unknown data: {', '.join(sorted(data))}")

    attrs = st.attrs
    actions.append(lambda: setattr(scene, "time", float(attrs["time"])))
    actions.append(lambda: setattr(scene, "step", int(attrs["step"])))
    actions.append(lambda: setattr(scene, "dt", float(attrs["dt"])))
    actions.append(lambda: setattr(scene, "skin", float(attrs["skin"])))
    return actions


def _generator(path: Path, state: dict) -> np.random.Generator:
    name = state.get("bit_generator") if isinstance(state, dict) else None
    cls = getattr(np.random, str(name), None)
    if not (isinstance(cls, type) and issubclass(cls, np.random.BitGenerator)):
        raise ValueError(f"checkpoint {path} has an unknown random generator {name!r}")
    bg = cls()
    try:
        bg.state = state
    except (TypeError, ValueError, KeyError) as exc:
        raise ValueError(f"checkpoint {path} has a bad random generator state: "
                         f"{_one_line(exc)}") from None
    return np.random.Generator(bg)


def load_checkpoint(path, scene: Scene, *, config_hash: str, stage: str
                    ) -> tuple[np.random.Generator, dict]:
    """Restore ``scene`` (already built for the same case) from ``path`` in place.

    Returns the restored random generator and the stage counters. Raises ``ValueError`` with a
    one-line message naming the file when the file is missing, not HDF5, truncated or damaged,
    of another format version, of another config or stage, or of another scene size; the scene
    is then left unchanged.
    """
    path = Path(path)
    st = _read(path)
    stored_hash, stored_stage = str(st.attrs["config_hash"]), str(st.attrs["stage"])
    if stored_hash != str(config_hash):
        raise ValueError(f"checkpoint {path} belongs to config {stored_hash[:8]}, "
                         f"this run is {str(config_hash)[:8]}")
    if stored_stage != str(stage):
        raise ValueError(f"checkpoint {path} belongs to stage {stored_stage!r}, "
                         f"this run is {str(stage)!r}")
    actions = _plan(path, st, scene)
    rng = _generator(path, st.attrs["rng_state"])
    for act in actions:
        act()
    return rng, st.attrs["counters"]


def checkpoint_info(path) -> dict:
    """The header of a readable checkpoint: config_hash, stage, created, program, n_particles,
    time, step, dt (ValueError like ``load_checkpoint`` otherwise)."""
    path = Path(path)
    st = _read(path)
    keys = ("config_hash", "stage", "created", "program", "n_particles", "time", "step", "dt")
    return {k: st.attrs.get(k) for k in keys}


def checkpoint_problem(path) -> str | None:
    """None when ``path`` is a complete, readable checkpoint of this format; else why not."""
    try:
        _read(Path(path))
    except ValueError as exc:
        return str(exc)
    return None


def latest_checkpoint(folder, name: str = CHECKPOINT_NAME,
                      report: Callable[[str], None] | None = None) -> Path | None:
    """The checkpoint to resume from in ``folder``: ``<name>`` when readable, else
    ``<name>.prev`` when that is readable, else None (also when neither exists).

    Falling back, or finding only unreadable files, is reported in one line through ``report``
    (default: ``warnings.warn``); the returned path says which file was used.
    """
    folder = Path(folder)
    current = folder / name
    prev = folder / (name + PREV_SUFFIX)
    say = report if report is not None else (lambda msg: warnings.warn(msg, RuntimeWarning,
                                                                       stacklevel=3))
    problems = []
    for candidate in (current, prev):
        if not candidate.exists():
            if candidate is current and prev.exists():
                problems.append(f"checkpoint {current} does not exist")
            continue
        problem = checkpoint_problem(candidate)
        if problem is None:
            if problems:
                say(f"{problems[0]}; resuming from the previous checkpoint {candidate}")
            return candidate
        problems.append(problem)
    if problems:
        say("; ".join(problems) + "; no usable checkpoint")
    return None
