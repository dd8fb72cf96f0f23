"""polysq against LIGGGHTS 3.8 on the sphere hopper (issue 7): throughput and Q*.

    .venv/bin/python benchmarks/bench_peer_liggghts.py --quick     # smoke size, ~1-2 min
    .venv/bin/python benchmarks/bench_peer_liggghts.py             # full benchmark (long)

Both codes run the same case file (benchmarks/peers/liggghts/*.yaml, one source of truth): the
LIGGGHTS deck peers/liggghts/hopper.lmp gets every number from a params file written here, and
its walls are polysq's own meshes (geometry.mesh.build_walls) saved as STL. README.md in that
folder maps every parameter and lists what differs.

Two measurements:

* throughput: a packed bed (packed once per code and cached under --out), the gate removed,
  then a fixed number of discharge steps timed in each code on 1 and 2 threads (polysq:
  NUMBA_NUM_THREADS) or MPI ranks (LIGGGHTS: mpirun -np). Particle-steps per second counts the
  particles left in the hopper at each step. Full: the paper's 6000-sphere bed, 20 000 steps;
  --quick: the 300-sphere bed of the quick case, 4 000 steps. ``--repeats R`` times every pair
  R times, the codes alternating, and adds the ratio of each code's fastest run.
* Q*: a reduced hopper case run to completion in both codes (packing, then discharge), Q* fitted
  by polysq's own pipeline.stages.flow_rate to each code's discharged mass against time.
  Full: sphere_theta30_reduced.yaml (1000 spheres); --quick: sphere_theta30_quick.yaml.

Timings are figures, not tests: nothing is asserted. Numba threads suffer badly when the cores
are shared (every parallel loop waits for a descheduled thread), so compare only runs taken on
an otherwise idle machine. Outputs go under --out (default runs/peer_liggghts, git-ignored).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from statistics import mean, stdev

HERE = Path(__file__).resolve().parent
PEER = HERE / "peers" / "liggghts"
DECK = PEER / "hopper.lmp"
ROOT = HERE.parent

FULL_THROUGHPUT = PEER / "sphere_theta30_full.yaml"
FULL_QSTAR = PEER / "sphere_theta30_reduced.yaml"
QUICK = PEER / "sphere_theta30_quick.yaml"


# -- the case and its LIGGGHTS parameters -------------------------------------------------------
def load(path):
    from polysq_cli.config.load import load_case

    case, _ = load_case(path)
    return case


def modified(case, **changes):
    """The case with top-level fields replaced (plain data), validated like a case file."""
    from polysq_cli.config.load import validate_data
    from polysq_cli.config.schema import Case

    data = case.model_dump(mode="json")
    data.update(changes)
    return validate_data(Case, data)


def with_output(case, directory: Path):
    out = case.output.model_dump(mode="json")
    out["directory"] = str(directory)
    return modified(case, output=out)


def peer_model(case) -> dict:
    """The contact law both codes run: polysq's (C_n, C_t) and LIGGGHTS' restitution e with
    the same damping, -sqrt(5/6) beta(e) = C_n (PHYSICS.md §7). Raises for cases the deck
    cannot express."""
    from polysq_cli.engine.scene import pair_table
    from polysq_cli.kernels.law_params import (P_C_N, P_C_T, P_CONTACT_MASS, P_MU_R,
                                               restitution_from_damping)

    if len(case.materials) != 1 or case.material_pairs:
        raise SystemExit("the LIGGGHTS peer deck supports one material and no material_pairs")
    if len(case.species) != 1 or case.species[0].shape.preset != "sphere":
        raise SystemExit("the LIGGGHTS peer deck supports one species of spheres")
    _, table = pair_table(case)
    row = table[0, 0]
    if row[P_MU_R] != 0.0:
        raise SystemExit("rolling friction is off in the LIGGGHTS peer deck; set it to 0")
    c_n, c_t = float(row[P_C_N]), float(row[P_C_T])
    # For spheres the contact-point mass of a restitution-given material is m*, so C_n is C_n.
    e = restitution_from_damping(c_n, clipped=False)
    beta = math.log(e) / math.sqrt(math.log(e) ** 2 + math.pi**2)
    return dict(c_n=c_n, c_t=c_t, restitution=e, beta=beta, contact_mass=bool(row[P_CONTACT_MASS]),
                tangential_matches=abs(c_t - c_n) <= 1e-12 * max(c_n, 1.0),
                e_clipped=restitution_from_damping(c_n, clipped=True))


def liggghts_params(case, folder: Path) -> dict:
    """Every number of the LIGGGHTS deck, from the case (README.md explains each)."""
    import numpy as np

    from polysq_cli.config import derive
    from polysq_cli.geometry.mesh import build_walls, orifice_z
    from polysq_cli.geometry.stl import save_stl
    from polysq_cli.pipeline.stages import every
    from polysq_cli.state.walls import WallMesh, Walls

    (mat,) = case.materials.values()
    sp = case.species[0]
    geo = case.geometry
    if geo.hopper is None or not geo.gate.enabled:
        raise SystemExit("the peer deck needs a hopper and a gate")
    pack, dis = case.stages[0], case.stages[1]
    if pack.kind != "packing" or dis.kind != "discharge" or len(case.stages) != 2:
        raise SystemExit("the peer deck runs exactly: packing, discharge")
    dt = derive.resolved_time_step(case)
    r = 0.5 * sp.d_eq
    box = geo.container
    model = peer_model(case)

    stl = folder / "stl"
    stl.mkdir(parents=True, exist_ok=True)
    walls = build_walls(geo)
    for name in ("container", "hopper"):
        save_stl(walls, stl / f"{name}.stl", binary=False, names=[name])
    # The gate is the plane through polysq's gate rectangle (the deck explains why).
    gate = walls.vertices[walls.triangles[walls.wall_id == walls.wall_index("gate")]]
    z_gate = float(gate[..., 2].mean())
    assert abs(z_gate - orifice_z(geo)) < 1e-12 and float(np.ptp(gate[..., 2])) < 1e-12

    z_cut = orifice_z(geo) - dis.cut_below_orifice
    # The discharge plane for massflow/mesh: the container's cross-section at z_cut.
    hx, hy = 0.5 * box.length, 0.5 * box.width
    cut = np.array([[-hx, -hy, z_cut], [hx, -hy, z_cut], [hx, hy, z_cut], [-hx, hy, z_cut]])
    save_stl(Walls.concatenate([WallMesh("cut", cut, np.array([[0, 1, 2], [0, 2, 3]]))]),
             stl / "cut.stl", binary=False)
    margin = sp.d_eq
    g = [float(x) for x in case.gravity]
    g_mag = math.sqrt(sum(x * x for x in g))
    ins_every = every(pack.insertion.interval, dt)
    return dict(
        xlo=-0.5 * box.length - margin, xhi=0.5 * box.length + margin,
        ylo=-0.5 * box.width - margin, yhi=0.5 * box.width + margin,
        zlo=z_cut - margin, zhi=box.height + margin,
        skin=0.1 * r,  # polysq: 0.1 of the smallest bounding radius (Scene.build)
        youngs=mat.youngs_modulus, poisson=mat.poisson_ratio, friction=mat.sliding_friction,
        restitution=model["restitution"], dt=dt,
        g_mag=g_mag, g_x=g[0] / g_mag, g_y=g[1] / g_mag, g_z=g[2] / g_mag,
        stl_container=stl / "container.stl", stl_hopper=stl / "hopper.stl", z_gate=z_gate,
        stl_cut=stl / "cut.stl",
        density=mat.density, radius=r, count=sp.count, seed=liggghts_seed(case.seed),
        ins_xlo=-0.5 * box.length, ins_xhi=0.5 * box.length,
        ins_ylo=-0.5 * box.width, ins_yhi=0.5 * box.width,
        ins_zlo=pack.insertion.region_bottom * box.height, ins_zhi=box.height,
        insert_every=ins_every, particle_rate=pack.insertion.batch_size / (ins_every * dt),
        max_attempts=pack.insertion.max_attempts,
        series_steps=every(case.output.series_interval, dt),
        thermo_every=every(case.output.series_interval, dt),
        ke_per_particle=pack.stop.kinetic_energy_per_particle, max_speed=pack.stop.max_speed,
        settle_steps=every(pack.stop.settle_time, dt), pack_max_steps=every(pack.stop.max_time, dt),
        z_cut=z_cut, rec_steps=every(dis.record_interval, dt),
        check_steps=10 * every(dis.record_interval, dt),
        discharged_fraction=dis.stop.discharged_fraction, jam_steps=every(dis.stop.jam_time, dt),
        dis_max_steps=every(dis.stop.max_time, dt),
    )


def liggghts_seed(seed: int) -> int:
    """A distinct LIGGGHTS insertion seed (a prime > 10000 below 2^31) per case seed."""
    return next_prime(100_000 + 1000 * (seed % 1_000_000))


def next_prime(n: int) -> int:
    """The smallest prime >= n (LIGGGHTS wants prime seeds > 10000)."""
    while n < 2 or any(n % k == 0 for k in range(2, math.isqrt(n) + 1)):
        n += 1
    return n


def packing_key(params: dict) -> str:
    """Hash of what the LIGGGHTS packing depends on (not the discharge or the file names)."""
    keep = {k: str(v) for k, v in params.items()
            if not k.startswith("stl_") and k not in (
                "z_cut", "rec_steps", "check_steps", "discharged_fraction", "jam_steps",
                "dis_max_steps")}
    return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:8]


# -- LIGGGHTS -------------------------------------------------------------------------------------
def liggghts_command(nprocs: int) -> list[str]:
    """LIGGGHTS serial, or under mpirun with ``nprocs`` ranks; screen output unbuffered
    (stdbuf) so that an error message survives MPI_Abort."""
    exe = shutil.which("liggghts") or "/usr/bin/liggghts"
    cmd = [exe]
    if shutil.which("stdbuf"):
        cmd = [shutil.which("stdbuf"), "-o0", "-e0"] + cmd
    if nprocs == 1:
        return cmd
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        raise SystemExit("mpirun not found: LIGGGHTS can only run serial here")
    launcher = [mpirun, "-np", str(nprocs), "--oversubscribe"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        launcher.append("--allow-run-as-root")
    return launcher + cmd


def run_liggghts(params: dict, folder: Path, nprocs: int, *, do_pack: bool, do_discharge: bool,
                 restart_in: Path | None = None, restart_out: Path | None = None,
                 **override) -> dict:
    """Run the deck once in ``folder``; returns the parsed records and timings."""
    folder.mkdir(parents=True, exist_ok=True)
    p = dict(params, **override)
    p.update(px=nprocs, py=1, pz=1, from_restart=int(restart_in is not None),
             restart_in=restart_in or "none", write_packed=int(restart_out is not None),
             restart_out=restart_out or "none", do_pack=int(do_pack),
             do_discharge=int(do_discharge), stamp_file=folder / "stamps.txt")
    (folder / "stamps.txt").unlink(missing_ok=True)
    lines = [f"variable {k} index {v!r}" if isinstance(v, float) else f"variable {k} index {v}"
             for k, v in p.items()]
    (folder / "params.lmp").write_text("\n".join(lines) + "\n")
    log = folder / "log.liggghts"
    cmd = liggghts_command(nprocs) + ["-in", str(DECK), "-var", "params",
                                      str(folder / "params.lmp"), "-log", str(log), "-nocite"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    t0 = time.perf_counter()
    with open(folder / "screen.txt", "w") as screen:
        proc = subprocess.run(cmd, cwd=folder, env=env, stdout=screen, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - t0
    text = log.read_text() if log.exists() else ""
    screen_text = (folder / "screen.txt").read_text(errors="replace")
    if proc.returncode != 0 or "ERROR" in text:
        err = [ln for ln in screen_text.splitlines() if "ERROR" in ln or "error" in ln]
        raise SystemExit(f"LIGGGHTS failed in {folder} (see {folder / 'screen.txt'}): "
                         + " | ".join(err[:3] or screen_text.splitlines()[-3:]))
    recs = [tuple(float(x) for x in m.groups())
            for m in re.finditer(r"^REC (\S+) (\S+) (\S+)$", text, re.M)]
    pack = re.search(r"^PACKSTATE (\S+) (\S+) (\S+)$", text, re.M)
    packed = re.search(r"^PACKED (.*)$", text, re.M)
    finished = re.search(r"^FINISHED (.*)$", text, re.M)
    end = re.search(r"^DISCHARGE (\S+) (\S+) (\S+)$", text, re.M)
    stamps = [float(x) for x in (folder / "stamps.txt").read_text().split()] \
        if (folder / "stamps.txt").exists() else []
    first_rec = text.find("\nREC ")
    loops = [(float(a), int(b)) for a, b in  # the discharge runs only
             re.findall(r"^Loop time of (\S+) on \d+ procs? for (\d+) steps",
                        text[first_rec:] if first_rec >= 0 else "", re.M)]
    return dict(records=recs, wall=wall, stamps=stamps, loops=loops,
                pack_state=tuple(float(x) for x in pack.groups()) if pack else None,
                packed=packed.group(1) if packed else None,
                finished=finished.group(1) if finished else None,
                end=tuple(float(x) for x in end.groups()) if end else None)


def liggghts_discharge_summary(res: dict, params: dict, window) -> dict:
    """Discharged mass against time from the REC lines, Q* by polysq's own fit."""
    from polysq_cli.pipeline.stages import flow_rate

    recs = res["records"]
    s0, _, n0 = recs[0]
    dt = params["dt"]
    bed = n0 * params["density"] * 4.0 / 3.0 * math.pi * params["radius"] ** 3
    rows = [dict(time_s=(s - s0) * dt, discharged_mass_kg=m, discharged_fraction=m / bed,
                 n_discharged=int(round(n0 - n))) for s, m, n in recs]
    fr = flow_rate(rows, tuple(window))
    steps = int(res["end"][0] - s0)
    wall = res["stamps"][-1] - res["stamps"][0] if len(res["stamps"]) >= 2 else float("nan")
    return dict(q_star=fr.q_star, r2=fr.r2, rows=rows, n0=int(n0), bed_mass=bed, steps=steps,
                wall=wall, particle_steps=particle_steps(
                    [(s - s0, n) for s, _, n in recs], steps),
                loop_time=sum(t for t, _ in res["loops"]))


def particle_steps(samples, steps) -> float:
    """Sum over steps of the particles in the system, from (step offset, particles after the
    removal at that step) samples taken at the record events."""
    total = 0.0
    for (s_a, n_a), (s_b, _) in zip(samples[:-1], samples[1:]):
        total += n_a * (s_b - s_a)
    if samples:
        total += samples[-1][1] * max(0, steps - samples[-1][0])
    return total


# -- polysq (in a subprocess, so that NUMBA_NUM_THREADS takes effect) -----------------------------
def run_worker(args: list[str], threads: int) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", *args],
                          env=env, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise SystemExit(f"polysq worker {args} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def worker(argv: list[str]) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["qstar", "pack", "throughput"])
    ap.add_argument("case")
    ap.add_argument("out")
    ap.add_argument("--steps", type=int, default=0)
    ap.add_argument("--seed", type=int, default=None)
    a = ap.parse_args(argv)
    case = with_output(load(a.case), Path(a.out))
    if a.seed is not None:
        case = modified(case, seed=a.seed)
    if a.mode == "qstar":
        print(json.dumps(polysq_qstar(case)))
    elif a.mode == "pack":
        print(json.dumps(dict(final=str(polysq_pack(case)))))
    else:
        print(json.dumps(polysq_throughput(case, a.steps)))


def polysq_qstar(case) -> dict:
    from polysq_cli.config.load import run_folder_name
    from polysq_cli.pipeline.runner import run_case

    t0 = time.perf_counter()
    results = run_case(case, force=True)
    wall = time.perf_counter() - t0
    pack, dis = results
    folder = Path(case.output.directory) / run_folder_name(case)
    import pandas as pd

    rec = pd.read_csv(folder / "02_discharge" / "discharge.csv")
    n0 = case.species[0].count - int(_waiting_after_packing(folder))
    samples = [(int(round(t / _dt(case))), n0 - int(n))
               for t, n in zip(rec["time_s"], rec["n_discharged"])]
    return dict(folder=str(folder), wall_total=wall, pack_wall=pack.wall_time,
                pack_steps=pack.steps, pack_finished=pack.finished, dis_wall=dis.wall_time,
                dis_steps=dis.steps, dis_finished=dis.finished,
                q_star=(dis.summary or {}).get("q_star_kg_s"), r2=(dis.summary or {}).get("r2"),
                n0=n0, bed_mass=(dis.summary or {}).get("bed_mass_kg"),
                particle_steps=particle_steps(samples, dis.steps))


def _dt(case) -> float:
    from polysq_cli.config import derive

    return derive.resolved_time_step(case)


def _waiting_after_packing(folder: Path) -> int:
    import pandas as pd

    series = pd.read_csv(folder / "01_packing" / "series.csv")
    return int(series["n_waiting"].iloc[-1]) if len(series) else 0


def polysq_pack(case) -> Path:
    """The packed bed of ``case``: a finished packing stage of the full case or of the
    packing-only case, else run the packing-only case now."""
    from polysq_cli.config.load import run_folder_name
    from polysq_cli.pipeline.runner import run_case, stage_hashes

    h = stage_hashes(case)[0]
    pack_only = modified(case, stages=[case.stages[0].model_dump(mode="json")])
    for c in (case, pack_only):
        sdir = Path(case.output.directory) / run_folder_name(c) / f"01_{case.stages[0].name}"
        done = sdir / "done.json"
        if done.exists() and json.loads(done.read_text()).get("stage_hash") == h:
            return sdir / "final.h5"
    run_case(pack_only)
    return (Path(case.output.directory) / run_folder_name(pack_only)
            / f"01_{case.stages[0].name}" / "final.h5")


def packed_scene(case):
    """A scene of ``case`` holding its packed bed (``polysq_pack``), the gate still closed."""
    from polysq_cli.engine.scene import scene_from_case
    from polysq_cli.io.checkpoint import load_checkpoint
    from polysq_cli.pipeline.runner import stage_hashes

    scene = scene_from_case(case)
    load_checkpoint(polysq_pack(case), scene, config_hash=stage_hashes(case)[0],
                    stage=case.stages[0].name)
    return scene


def polysq_throughput(case, steps: int) -> dict:
    """Time ``steps`` discharge steps from the packed bed (kernels loaded beforehand)."""
    import copy

    from polysq_cli.engine.step import advance
    from polysq_cli.geometry.mesh import orifice_z
    from polysq_cli.pipeline.stages import Counters, StageWriters, run_discharge
    from polysq_cli.state.particles import ACTIVE

    scene = packed_scene(case)
    warm = copy.deepcopy(scene)  # load every compiled kernel (numba cache) outside the timing
    warm.walls.set_active("gate", False)
    advance(warm, 3)
    del warm
    stage = case.stages[1]
    data = stage.model_dump(mode="json")
    data["stop"]["max_time"] = steps * scene.dt
    data["stop"]["jam_time"] = 1e6
    from polysq_cli.config.load import validate_data
    from polysq_cli.config.schema import DischargeStage

    stage = validate_data(DischargeStage, data)
    n0 = int((scene.particles.status == ACTIVE).sum())
    counters = Counters(start_step=scene.step)
    writers = StageWriters()
    z_cut = orifice_z(case.geometry) - stage.cut_below_orifice
    t0 = time.perf_counter()
    run_discharge(scene, stage, z_cut, counters, writers, case.output)
    wall = time.perf_counter() - t0
    done = scene.step - counters.start_step
    samples = [(int(round(r["time_s"] / scene.dt)), n0 - r["n_discharged"])
               for r in writers.records]
    return dict(wall=wall, steps=done, n0=n0, particle_steps=particle_steps(samples, done),
                threads=int(os.environ.get("NUMBA_NUM_THREADS", "0")))


# -- the benchmark ----------------------------------------------------------------------------------
def liggghts_folder(out: Path, case, params) -> Path:
    return out / "liggghts" / f"{case.name}-{packing_key(params)}"


def liggghts_case(out: Path, case) -> tuple[dict, Path]:
    """The deck parameters of ``case`` with its STL files in its LIGGGHTS folder."""
    params = liggghts_params(case, out / "liggghts" / "stl-tmp")
    base = liggghts_folder(out, case, params)
    return liggghts_params(case, base), base


def liggghts_packed(out: Path, case, nprocs: int) -> tuple[dict, Path]:
    """The cached LIGGGHTS packed bed of ``case`` (packed now if missing)."""
    params, base = liggghts_case(out, case)
    restart = base / "packed.restart"
    if not restart.exists():
        res = run_liggghts(params, base / "pack", nprocs, do_pack=True, do_discharge=False,
                           restart_out=restart)
        print(f"  LIGGGHTS packing: {res['packed']}, {res['wall']:.1f} s wall", flush=True)
    return params, restart


def qstar(case_path: Path, out: Path, threads: int, seeds: int = 1) -> list[dict]:
    """Q* of the case in both codes, for ``seeds`` insertion seeds (case seed, +1, ...)."""
    base_case = with_output(load(case_path), out / "polysq")
    print(f"Q* case {case_path.name}: {base_case.species[0].count} spheres, "
          f"dt = {_dt(base_case):.3g} s, {seeds} seed(s)", flush=True)
    rows = []
    for k in range(seeds):
        case = modified(base_case, seed=base_case.seed + k)
        t = time.perf_counter()
        ps = run_worker(["qstar", str(case_path), str(out / "polysq"), "--seed",
                         str(case.seed)], threads)
        print(f"  seed {case.seed}, polysq: packing {ps['pack_finished']} after "
              f"{ps['pack_steps']} steps, discharge {ps['dis_finished']} after "
              f"{ps['dis_steps']} steps, {time.perf_counter() - t:.1f} s", flush=True)
        rows.append(dict(code="polysq", threads=threads, seed=case.seed, particles=ps["n0"],
                         steps=ps["dis_steps"], wall=ps["dis_wall"],
                         pps=ps["particle_steps"] / ps["dis_wall"], q=ps["q_star"],
                         r2=ps["r2"]))

        params, base = liggghts_case(out, case)
        restart = base / "packed.restart"
        res = run_liggghts(params, base / f"qstar-np{threads}", threads, do_pack=True,
                           do_discharge=True,
                           restart_out=None if restart.exists() else restart)
        summ = liggghts_discharge_summary(res, params, case.stages[1].flow_rate_window)
        (base / f"qstar-np{threads}" / "discharge.json").write_text(json.dumps(summ["rows"]))
        print(f"  seed {case.seed}, LIGGGHTS: packing {res['packed']}, discharge "
              f"{res['finished']} after {summ['steps']} steps, {res['wall']:.1f} s", flush=True)
        rows.append(dict(code="LIGGGHTS", threads=threads, seed=case.seed, particles=summ["n0"],
                         steps=summ["steps"], wall=summ["wall"],
                         pps=summ["particle_steps"] / summ["wall"], q=summ["q_star"],
                         r2=summ["r2"]))
    return rows


def throughput(case_path: Path, out: Path, steps: int, thread_list: list[int],
               repeats: int = 1) -> list[dict]:
    """Rows of the timed discharges: for each repeat, each thread count, polysq then LIGGGHTS
    (the codes alternate, so that a slow phase of the shared machine hits both)."""
    case = with_output(load(case_path), out / "polysq")
    rec = max(1, round(case.stages[1].record_interval / _dt(case)))
    steps = -(-steps // rec) * rec  # whole record periods
    print(f"throughput case {case_path.name}: {case.species[0].count} spheres, about {steps} "
          "steps of discharge from the packed bed", flush=True)
    print("  packed beds (made once, then cached under --out) ...", flush=True)
    t = time.perf_counter()
    run_worker(["pack", str(case_path), str(out / "polysq")], max(thread_list))
    print(f"  polysq packed bed ready ({time.perf_counter() - t:.1f} s)", flush=True)
    params, restart = liggghts_packed(out, case, max(thread_list))
    rows = []
    for n in [n for _ in range(repeats) for n in thread_list]:
        ps = run_worker(["throughput", str(case_path), str(out / "polysq"), "--steps",
                         str(steps)], n)
        rows.append(dict(code="polysq", threads=n, particles=ps["n0"], steps=ps["steps"],
                         wall=ps["wall"], pps=ps["particle_steps"] / ps["wall"], q=None))
        print(f"  polysq {n} thread(s): {ps['steps']} steps, {ps['wall']:.1f} s", flush=True)
        # polysq's stage ends on its event grid; LIGGGHTS runs exactly as many steps.
        folder = liggghts_folder(out, case, params) / f"throughput-np{n}"
        res = run_liggghts(params, folder, n, do_pack=False, do_discharge=True,
                           restart_in=restart, dis_max_steps=ps["steps"],
                           check_steps=ps["steps"], jam_steps=10**9, discharged_fraction=1.0)
        summ = liggghts_discharge_summary(res, params, case.stages[1].flow_rate_window)
        rows.append(dict(code="LIGGGHTS", threads=n, particles=summ["n0"], steps=summ["steps"],
                         wall=summ["wall"], pps=summ["particle_steps"] / summ["wall"], q=None,
                         loop=summ["loop_time"]))
        print(f"  LIGGGHTS {n} rank(s): {summ['steps']} steps, {summ['wall']:.1f} s "
              f"(of which {summ['loop_time']:.1f} s in the run loops)", flush=True)
    return rows


def fmt(x, spec):
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def table(title: str, rows: list[dict]) -> None:
    seeded = any("seed" in r for r in rows)
    print(f"\n{title}")
    print(f"{'code':9s} {'threads':>7s}" + (f" {'seed':>5s}" if seeded else "")
          + f" {'particles':>9s} {'steps':>8s} {'wall s':>8s} {'particle-steps/s':>16s}"
          f" {'Q* kg/s':>9s}")
    for r in rows:
        print(f"{r['code']:9s} {r['threads']:7d}" + (f" {r['seed']:5d}" if seeded else "")
              + f" {r['particles']:9d} {r['steps']:8d} {r['wall']:8.2f} {r['pps']:16.4g}"
              f" {fmt(r.get('q'), '9.4f')}")
    for n in sorted({r["threads"] for r in rows}):
        a = [r for r in rows if r["threads"] == n and r["code"] == "polysq"]
        b = [r for r in rows if r["threads"] == n and r["code"] == "LIGGGHTS"]
        if not (a and b):
            continue
        pps = sum(r["pps"] for r in a) / len(a) / (sum(r["pps"] for r in b) / len(b))
        line = f"polysq/LIGGGHTS at {n} thread(s)/rank(s): throughput {pps:.3g}"
        if len(a) > 1 and len(b) > 1:
            best = max(r["pps"] for r in a) / max(r["pps"] for r in b)
            line += (f" (means of {len(a)} / {len(b)} runs; fastest against fastest "
                     f"{best:.3g})")
        qa = [r["q"] for r in a if r.get("q") is not None and not math.isnan(r["q"])]
        qb = [r["q"] for r in b if r.get("q") is not None and not math.isnan(r["q"])]
        if qa and qb:
            line += f", Q* {mean(qa) / mean(qb):.4f}"
            if len(qa) > 1 and len(qb) > 1:
                line += (f" (mean Q* polysq {mean(qa):.4f} +- {stdev(qa):.4f}, LIGGGHTS "
                         f"{mean(qb):.4f} +- {stdev(qb):.4f} kg/s over {len(qa)} seeds)")
        print(line)


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        return worker(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke variant (~1-2 minutes)")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "peer_liggghts",
                    help="output folder (default runs/peer_liggghts)")
    ap.add_argument("--threads", default=None,
                    help="comma-separated thread/rank counts for the throughput runs "
                         "(default 1,2; --quick: 1)")
    ap.add_argument("--steps", type=int, default=None,
                    help="discharge steps timed per throughput run (default 20000; --quick 4000)")
    ap.add_argument("--qstar-threads", type=int, default=None,
                    help="threads/ranks of the Q* runs (default 2; --quick: 1)")
    ap.add_argument("--qstar-case", type=Path, default=None,
                    help="case file of the Q* comparison (default sphere_theta30_reduced.yaml; "
                         "--quick: sphere_theta30_quick.yaml); sphere_theta30_full.yaml is the "
                         "paper's case (hours in polysq)")
    ap.add_argument("--qstar-seeds", type=int, default=1,
                    help="run the Q* case for this many insertion seeds (case seed, +1, ...) "
                         "and compare the means (one bed scatters by several per cent)")
    ap.add_argument("--repeats", type=int, default=1,
                    help="time each throughput pair this many times, the codes alternating; "
                         "the table adds the ratio of the fastest runs (the shared machine's "
                         "phases scatter single runs by up to 2 x)")
    ap.add_argument("--skip-qstar", action="store_true")
    ap.add_argument("--skip-throughput", action="store_true")
    a = ap.parse_args(argv)
    if a.repeats < 1:
        ap.error("--repeats must be at least 1")
    threads = [int(x) for x in (a.threads or ("1" if a.quick else "1,2")).split(",")]
    steps = a.steps or (4000 if a.quick else 20000)
    q_threads = a.qstar_threads or (1 if a.quick else 2)
    case_t = QUICK if a.quick else FULL_THROUGHPUT
    case_q = a.qstar_case or (QUICK if a.quick else FULL_QSTAR)
    a.out = a.out.resolve()  # the polysq workers run in the repository root
    a.out.mkdir(parents=True, exist_ok=True)

    model = peer_model(load(case_q))
    print(f"contact law: polysq C_n = {model['c_n']:.6g}, C_t = {model['c_t']:.6g}; LIGGGHTS "
          f"e = {model['restitution']:.6f} (beta = {model['beta']:.6f}), same damping on the "
          "tangential spring" + ("" if model["tangential_matches"] else
                                  " (polysq's C_t differs: LIGGGHTS cannot match it)"))
    print(f"(both clip the total normal force at zero: the 1-D e is then "
          f"{model['e_clipped']:.4f} in both)")
    t0 = time.perf_counter()
    q_rows = [] if a.skip_qstar else qstar(case_q, a.out, q_threads, a.qstar_seeds)
    t_rows = [] if a.skip_throughput else throughput(case_t, a.out, steps, threads, a.repeats)
    print("\nTimings from a machine that may be shared: compare ratios within one run only.")
    if t_rows:
        table(f"Throughput, discharge from the packed bed ({case_t.name})", t_rows)
    if q_rows:
        table(f"Q* (discharge stage, {case_q.name}; Q* fitted between "
              f"{load(case_q).stages[1].flow_rate_window} discharged)", q_rows)
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
