"""trajectory.h5: static data once, per-frame particle state chunked by frame (DESIGN.md §5).

Layout (format ``polysq-trajectory``, version ``FORMAT_VERSION``)::

    /            attrs: format, format_version, program, n_particles, units_length ("m"),
                        units_velocity ("m/s"), units_angular_velocity ("rad/s"),
                        units_time ("s"), quat_frame, pos_reference, status_codes (JSON),
                        compression
    /static      the caller's arrays (shape ids, masses, ...), written once
    /frames      time (F,) s, pos (F, N, 3) m, quat (F, N, 4), vel (F, N, 3) m/s,
                 omega (F, N, 3) rad/s (float64); status (F, N) int8; each with a ``units``
                 attribute (quat: "1", status: "code")

The frame datasets are resizable along F, gzip-compressed (level 4, shuffle filter) and chunked
one frame per chunk (``time``: ``TIME_CHUNK`` frames per chunk, one chunk per frame would cost
more in index than in data). N never changes; ``status`` marks waiting and discharged particles
(``state.particles`` codes). Positions are mass centres; ``quat`` rotates the principal frame to
the world, (w, x, y, z).

A new file is built under a temporary name and moved into place (``os.replace``) with its
header and empty datasets, so ``trajectory.h5`` is never a half-written header. ``append``
writes the per-particle datasets first and ``time`` last; by default every frame is flushed to
disk. HDF5 writes the new lengths of the datasets in its own order when it flushes, so
a writer killed in a flush can leave ``time`` one frame longer than ``pos`` (or the reverse): the
complete frames are the first ``min`` of the frame datasets' lengths, which is what
``read_trajectory`` returns and ``TrajectoryWriter.resume`` keeps.
``TrajectoryWriter.resume`` drops every frame after the checkpoint time, so a resumed run holds
exactly the frames of an uninterrupted one. It never changes the file in place: the kept frames
are copied to a temporary file in the same folder, which then replaces the file (``os.replace``),
so a resume killed half-way leaves the previous file as it was.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from polysq_cli import __version__
from polysq_cli.io.durable import fsync_dir, fsync_file, one_line, temporary_name
from polysq_cli.state.particles import ACTIVE, DISCHARGED, WAITING

FORMAT = "polysq-trajectory"
FORMAT_VERSION = 1
TRAJECTORY_NAME = "trajectory.h5"
GZIP_LEVEL = 4
TIME_CHUNK = 1024
_COPY_BLOCK = 64  # frames copied at a time when a resume rewrites the file

#: name -> (per-particle tail shape, dtype, units); ``time`` is handled apart.
FRAME_FIELDS = {
    "pos": ((3,), np.float64, "m"),
    "quat": ((4,), np.float64, "1"),
    "vel": ((3,), np.float64, "m/s"),
    "omega": ((3,), np.float64, "rad/s"),
    "status": ((), np.int8, "code"),
}


class TrajectoryWriter:
    """Appends frames of N particles to a trajectory file (see the module docstring).

    ``flush_every`` frames are buffered by HDF5 before the file is flushed (1: every frame).
    Usable as a context manager.
    """

    def __init__(self, path, static: dict[str, np.ndarray], n: int, *, flush_every: int = 1):
        self.path = Path(path)
        self.n = int(n)
        if self.n < 1:
            raise ValueError(f"trajectory {self.path}: needs at least one particle, got {n}")
        self.flush_every = max(1, int(flush_every))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # Built under a temporary name and moved into place complete: a process killed while
        # HDF5 writes the new file's header never leaves an unreadable trajectory.h5.
        tmp = temporary_name(self.path)
        try:
            f = self._new_file(tmp, static)
            try:
                fsync_file(tmp)
                os.replace(tmp, self.path)  # the open handle follows the file
            except BaseException:
                f.close()
                raise
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self._attach(f)

    def _new_file(self, target: Path, static: dict[str, np.ndarray]) -> h5py.File:
        """Create an empty trajectory of ``self.n`` particles at ``target``; open, flushed."""
        f = h5py.File(target, "w")
        try:
            a = f.attrs
            a["format"] = FORMAT
            a["format_version"] = FORMAT_VERSION
            a["program"] = f"polysq {__version__}"
            a["n_particles"] = self.n
            a["units_length"] = "m"
            a["units_velocity"] = "m/s"
            a["units_angular_velocity"] = "rad/s"
            a["units_time"] = "s"
            a["quat_frame"] = "principal -> world, (w, x, y, z)"
            a["pos_reference"] = "mass centre"
            a["status_codes"] = json.dumps({"active": ACTIVE, "waiting": WAITING,
                                            "discharged": DISCHARGED})
            a["compression"] = f"gzip {GZIP_LEVEL}, shuffle, one frame per chunk"
            g = f.create_group("static")
            for name, value in static.items():
                arr = np.asarray(value)
                if arr.dtype.kind == "U":
                    g.create_dataset(name, data=arr.astype(object),
                                     dtype=h5py.string_dtype())
                else:
                    g.create_dataset(name, data=arr)
            fr = f.create_group("frames")
            t = fr.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64,
                                  chunks=(TIME_CHUNK,), compression="gzip",
                                  compression_opts=GZIP_LEVEL, shuffle=True)
            t.attrs["units"] = "s"
            for name, (tail, dtype, units) in FRAME_FIELDS.items():
                ds = fr.create_dataset(name, shape=(0, self.n) + tail,
                                       maxshape=(None, self.n) + tail, dtype=dtype,
                                       chunks=(1, self.n) + tail, compression="gzip",
                                       compression_opts=GZIP_LEVEL, shuffle=True)
                ds.attrs["units"] = units
            f.flush()
        except BaseException:
            f.close()
            raise
        return f

    def _attach(self, f: h5py.File) -> None:
        self._f = f
        self._frames = f["frames"]
        self._pending = 0
        t = self._frames["time"]
        self._last_time = float(t[-1]) if t.shape[0] else -np.inf

    @classmethod
    def resume(cls, path, n: int, up_to_time: float, *, flush_every: int = 1
               ) -> "TrajectoryWriter":
        """Reopen ``path`` for appending, keeping only the complete frames with
        time <= ``up_to_time``. ValueError naming the file when it is missing, unreadable,
        not a trajectory or holds another number of particles.

        The kept frames go to a new file that atomically replaces ``path`` (see the module
        docstring); the file's attributes and static data are carried over unchanged.
        """
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"trajectory {path} does not exist")
        try:
            src = h5py.File(path, "r")
        except OSError as exc:
            raise ValueError(f"trajectory {path} cannot be opened: {one_line(exc)}") from None
        self = cls.__new__(cls)
        self.path = path
        self.flush_every = max(1, int(flush_every))
        self._f = None
        tmp = temporary_name(path)
        try:
            with src:
                if src.attrs.get("format") != FORMAT or "frames" not in src:
                    raise ValueError(f"trajectory {path} is not a polysq trajectory")
                if src.attrs.get("format_version") != FORMAT_VERSION:
                    raise ValueError(f"trajectory {path} has format version "
                                     f"{src.attrs.get('format_version')}, this program writes "
                                     f"version {FORMAT_VERSION}")
                self.n = int(src.attrs["n_particles"])
                if self.n != int(n):
                    raise ValueError(f"trajectory {path} holds {self.n} particles, this scene "
                                     f"has {n}")
                fr = src["frames"]
                complete = complete_frames(fr)
                times = fr["time"][:complete]
                if np.any(np.diff(times) <= 0):
                    raise ValueError(f"trajectory {path}: frame times are not increasing")
                keep = int(np.searchsorted(times, float(up_to_time), side="right"))
                static = {name: _read_static(ds) for name, ds in src["static"].items()}
                self._attach(self._new_file(tmp, static))
                for key, value in src.attrs.items():
                    self._f.attrs[key] = value
                for first in range(0, keep, _COPY_BLOCK):  # bounded memory for long runs
                    last = min(keep, first + _COPY_BLOCK)
                    for name in ("time", *FRAME_FIELDS):
                        ds = self._frames[name]
                        ds.resize(last, axis=0)
                        ds[first:last] = fr[name][first:last]
            self._f.flush()
            fsync_file(tmp)
            os.replace(tmp, path)  # the open handle follows the file to its new name
        except BaseException as exc:
            if self._f is not None:
                self._f.close()
            tmp.unlink(missing_ok=True)
            if isinstance(exc, (OSError, KeyError)):
                raise ValueError(f"trajectory {path} is damaged: {one_line(exc)}") from None
            raise
        fsync_dir(path.parent)
        self._last_time = float(times[keep - 1]) if keep else -np.inf
        return self

    @property
    def frames(self) -> int:
        return int(self._frames["time"].shape[0])

    def append(self, time, pos, quat, vel, omega, status) -> None:
        """Add one frame (time in s; arrays of N rows; status as ``state.particles`` codes)."""
        time = float(time)
        if not time > self._last_time:
            raise ValueError(f"trajectory {self.path}: frame time {time!r} does not follow "
                             f"{self._last_time!r}")
        values = {"pos": pos, "quat": quat, "vel": vel, "omega": omega, "status": status}
        arrays = {}
        for name, (tail, dtype, _) in FRAME_FIELDS.items():
            arr = np.asarray(values[name])
            want = (self.n,) + tail
            if arr.shape != want:
                raise ValueError(f"trajectory {self.path}: {name} has shape {arr.shape}, "
                                 f"expected {want}")
            if dtype is np.int8:
                if arr.size and (arr.min() < np.iinfo(np.int8).min
                                 or arr.max() > np.iinfo(np.int8).max):
                    raise ValueError(f"trajectory {self.path}: status codes out of int8 range")
            arrays[name] = arr.astype(dtype, copy=False)
        k = self.frames
        for name, arr in arrays.items():
            ds = self._frames[name]
            ds.resize(k + 1, axis=0)
            ds[k] = arr
        t = self._frames["time"]
        t.resize(k + 1, axis=0)
        t[k] = time
        self._last_time = time
        self._pending += 1
        if self._pending >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        self._f.flush()
        self._pending = 0

    def close(self) -> None:
        if self._f.id.valid:
            self._f.flush()
            self._f.close()

    def __enter__(self) -> "TrajectoryWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def complete_frames(frames: h5py.Group) -> int:
    """The number of complete frames of a trajectory's /frames group: the shortest of its
    datasets (a writer killed in a flush may leave one of them a frame longer)."""
    return min(frames[name].shape[0] for name in ("time", *FRAME_FIELDS))


def _read_static(ds: h5py.Dataset) -> np.ndarray:
    """A /static dataset as written: text as a numpy string array, the rest as stored."""
    if h5py.check_string_dtype(ds.dtype) is not None:
        return np.array(ds.asstr()[()], dtype=str)
    return ds[()]


def read_trajectory(path) -> dict:
    """The whole file in memory: ``{"attrs": {...}, "static": {...}, "time": (F,),
    "pos": (F, N, 3), "quat", "vel", "omega", "status": (F, N) int8}``, F the number of
    complete frames."""
    path = Path(path)
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise ValueError(f"trajectory {path} is not a polysq trajectory")
        out = {"attrs": {k: (v.item() if isinstance(v, np.generic) else v)
                         for k, v in f.attrs.items()}}
        static = {}
        for name, ds in f["static"].items():
            value = ds[()]
            if h5py.check_string_dtype(ds.dtype) is not None:
                value = ds.asstr()[()]
            static[name] = value
        out["static"] = static
        fr = f["frames"]
        # A writer killed in a flush may leave one dataset a frame longer than the others.
        complete = complete_frames(fr)
        out["time"] = fr["time"][:complete]
        for name in FRAME_FIELDS:
            out[name] = fr[name][:complete]
    return out
