"""The benchmark suite in one command: runs the benchmarks of a profile and appends what they print
to benchmarks/RESULTS.md, with the command, the date, the commit and the machine.

    .venv/bin/python benchmarks/run_all.py [--profile quick|standard|full] [--only a,b]
        [--list] [--no-append] [--results benchmarks/RESULTS.md]

Profiles (wall times on the 2-core machine):

* ``quick`` (about 1 min): most benchmarks in a reduced form, a smoke test of the suite;
* ``standard`` (about 1 h): the figures issue 7 asks for (contact kernels, settled beds of the
  five shape classes on 1 and 2 threads, cost against particle count, start-up, mass
  properties, broad phase, mesh contacts, guard cost, Newton tolerance, hemisphere impact, the
  stress matrix, LIGGGHTS on the paper-size sphere hopper and on the reduced case's Q*, Yade);
* ``full`` (several hours): ``standard`` plus Q* work-precision (32 seeds), the blocky impacts
  and the 6000-sphere Q* against LIGGGHTS.

Each benchmark runs as its own process, one after the other (never two at once: they time the
machine); a failing one is recorded with its exit code and the suite goes on, ending with exit
code 1. The section is appended only when the suite is complete (or interrupted with Ctrl-C:
then with what finished), by writing the whole file anew and renaming it over the old one, so
RESULTS.md is never left half-written. Timings are comparable only within one section: compare
ratios measured in one run.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


@dataclass(frozen=True)
class Bench:
    name: str
    script: str
    args: tuple[str, ...] = ()
    what: str = ""

    def argv(self) -> list[str]:
        return [sys.executable, str(HERE / self.script), *self.args]

    def shown(self) -> str:
        return " ".join([".venv/bin/python", f"benchmarks/{self.script}", *self.args])


QUICK = (
    Bench("contact", "bench_contact.py", ("--poses", "2000"), "µs per contact, per pair class"),
    Bench("beds", "bench_throughput.py", ("--particles", "300", "--shapes", "sphere,pebble",
                                          "--threads", "1,2", "--steps", "100",
                                          "--settle", "0.01"),
          "settled beds: particle-steps/s, ns per contact"),
    Bench("startup", "bench_startup.py", ("--runs", "2"), "start-up with a warm cache"),
    Bench("mass", "bench_mass.py", (), "mass properties: closed form vs grid"),
    Bench("mesh", "bench_mesh.py", ("--particles", "2000"), "particle-mesh contacts"),
    Bench("guard", "bench_guard.py", ("--particles", "300", "--blocks", "2"),
          "cost of the instability guard"),
    Bench("stress", "bench_stress.py", ("--quick",), "stress matrix, reduced"),
    Bench("liggghts", "bench_peer_liggghts.py", ("--quick",), "LIGGGHTS side by side, smoke"),
)

STANDARD = (
    Bench("contact", "bench_contact.py", (), "µs per contact, per pair class, cold and warm"),
    Bench("beds", "bench_throughput.py", ("--shapes", "sphere,sq_sphere,ellipsoid,cube,pebble",
                                          "--threads", "1,2", "--steps", "300"),
          "settled beds of 1500: particle-steps/s, ns per contact, 1 and 2 threads"),
    Bench("scaling", "bench_throughput.py", ("--threads", "2", "--particles", "100",
                                             "--shapes", "sphere", "--steps", "100",
                                             "--scaling", "sphere:1000,4000,16000,64000"),
          "cost against particle count"),
    Bench("startup", "bench_startup.py", (), "start-up with a warm cache"),
    Bench("mass", "bench_mass.py", (), "mass properties: closed form vs grid"),
    Bench("broadphase", "bench_broadphase.py", (), "neighbour-list builds"),
    Bench("mesh", "bench_mesh.py", (), "particle-mesh contacts"),
    Bench("guard", "bench_guard.py", (), "cost of the instability guard"),
    Bench("newton", "bench_newton_tolerance.py", (), "Newton tolerance: time against error"),
    Bench("impact", "bench_impact.py", (), "hemisphere impact: time step and tolerance"),
    Bench("stress", "bench_stress.py", (), "stress matrix"),
    Bench("liggghts", "bench_peer_liggghts.py", ("--threads", "1,2", "--steps", "10000"),
          "LIGGGHTS: 6000-sphere throughput, reduced-case Q*"),
    Bench("yade", "bench_peer_yade.py", (), "Yade level-set cube-like bed"),
)

FULL = STANDARD + (
    Bench("qstar-precision", "bench_qstar_precision.py", ("--jobs", "2"),
          "Q* work-precision, 32 seeds"),
    Bench("impact-blocky", "bench_impact_blocky.py", (), "blocky elastic impacts"),
    Bench("liggghts-qstar-full", "bench_peer_liggghts.py",
          ("--skip-throughput", "--qstar-case",
           "benchmarks/peers/liggghts/sphere_theta30_full.yaml"),
          "Q* of the 6000-sphere hopper against LIGGGHTS"),
)

PROFILES = {"quick": QUICK, "standard": STANDARD, "full": FULL}


def _git(*args: str) -> str:
    try:
        out = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                             timeout=30)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def machine() -> str:
    """One line: CPU model, cores, memory, Python, numba and its threading layer, load."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        pages = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        mem = f", {pages / 2**30:.0f} GiB"
    except (ValueError, OSError, AttributeError):
        pass
    try:
        load = "load average %.2f %.2f %.2f" % os.getloadavg()
    except OSError:
        load = "load average unknown"
    import numba

    import polysq_cli  # noqa: F401 - sets numba's threading-layer priority as every run has it

    layer = os.environ.get("NUMBA_THREADING_LAYER") or \
        "priority " + os.environ.get("NUMBA_THREADING_LAYER_PRIORITY", "numba's default")
    return (f"{model}, {os.cpu_count()} logical cores{mem}; Python "
            f"{platform.python_version()}, numba {numba.__version__} (threading layer "
            f"{layer}); {load} at the start")


def run_one(bench: Bench) -> tuple[int, float, str]:
    """(exit code, wall s, output) of one benchmark process."""
    t0 = time.perf_counter()
    proc = subprocess.run(bench.argv(), cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    text = proc.stdout
    if proc.stderr.strip():
        text += ("\n" if text and not text.endswith("\n") else "") + proc.stderr
    return proc.returncode, wall, text.rstrip("\n")


def section(command: str, profile: str, started: dt.datetime, ended: dt.datetime,
            results: list[tuple[Bench, int, float, str]], interrupted: bool) -> str:
    commit = _git("rev-parse", "--short", "HEAD") or "unknown"
    if _git("status", "--porcelain", "--untracked-files=no"):
        commit += " with uncommitted changes"
    lines = [f"## Benchmark suite, profile {profile}: {started:%Y-%m-%d %H:%M} UTC", "",
             f"`{command}` — {started:%Y-%m-%d %H:%M:%S} to {ended:%H:%M:%S} UTC, commit "
             f"{commit}.", "", f"Machine: {machine()}.", ""]
    if interrupted:
        lines += ["Interrupted: only the benchmarks below finished.", ""]
    failed = [b.name for b, code, _, _ in results if code != 0]
    lines += [f"{len(results)} benchmarks, {len(failed)} failed"
              + (f" ({', '.join(failed)})" if failed else "") + ".", ""]
    for bench, code, wall, text in results:
        status = "" if code == 0 else f", **exit code {code}**"
        lines += [f"### {bench.name}: {bench.what}", "",
                  f"`{bench.shown()}` — {wall:.0f} s{status}", "", "```", text, "```", ""]
    return "\n".join(lines)


def append_atomically(path: Path, text: str) -> None:
    """Add ``text`` at the end of ``path`` by writing the whole file anew and renaming it over
    the old one (``io.durable.write_atomic``): a reader sees the old file or the new one."""
    from polysq_cli.io.durable import write_atomic

    old = path.read_text() if path.exists() else ""
    sep = "" if not old or old.endswith("\n\n") else ("\n" if old.endswith("\n") else "\n\n")
    mode = path.stat().st_mode & 0o777 if path.exists() else 0o644
    write_atomic(path, old + sep + text.rstrip("\n") + "\n", mode=mode)


def main(argv: list[str] | None = None, profiles: dict | None = None) -> int:
    profiles = PROFILES if profiles is None else profiles
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", choices=sorted(profiles), default="standard")
    ap.add_argument("--only", default="", help="comma-separated benchmark names of the profile")
    ap.add_argument("--list", action="store_true", help="print the profile's benchmarks and exit")
    ap.add_argument("--no-append", action="store_true", help="print the section, do not append")
    ap.add_argument("--results", default=str(HERE / "RESULTS.md"))
    args = ap.parse_args(argv)
    chosen = list(profiles[args.profile])
    if args.only:
        names = [n.strip() for n in args.only.split(",") if n.strip()]
        known = {b.name for b in chosen}
        unknown = [n for n in names if n not in known]
        if unknown:
            print(f"error: --only: {', '.join(unknown)} not in profile {args.profile} "
                  f"(it has {', '.join(b.name for b in chosen)})", file=sys.stderr)
            return 2
        chosen = [b for b in chosen if b.name in names]
    if args.list:
        for b in chosen:
            print(f"{b.name:20s} {b.shown()}")
        return 0
    results_path = Path(args.results)
    if not args.no_append and not results_path.parent.is_dir():
        print(f"error: --results: folder {results_path.parent} does not exist", file=sys.stderr)
        return 2
    command = " ".join([".venv/bin/python", "benchmarks/run_all.py",
                        *(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))])
    started = dt.datetime.now(dt.timezone.utc)
    results = []
    interrupted = False
    try:
        for b in chosen:
            print(f"[{len(results) + 1}/{len(chosen)}] {b.name}: {b.shown()}", flush=True)
            code, wall, text = run_one(b)
            print(f"    {'ok' if code == 0 else f'exit code {code}'}, {wall:.0f} s", flush=True)
            results.append((b, code, wall, text))
    except KeyboardInterrupt:
        interrupted = True
    text = section(command, args.profile, started, dt.datetime.now(dt.timezone.utc), results,
                   interrupted)
    if args.no_append:
        print(text)
    elif results:
        append_atomically(results_path, text)
        print(f"appended to {results_path}")
    if interrupted:
        return 130
    return 1 if any(code != 0 for _, code, _, _ in results) else 0


if __name__ == "__main__":
    sys.exit(main())
