"""benchmarks/run_all.py, the suite in one command: the section it appends and how it fails.

The real profiles time the machine for minutes to hours; these tests give ``main`` profiles of
tiny stand-in scripts instead, and check that every benchmark of the real profiles exists and
accepts its arguments (``--help`` parses them without running)."""

import subprocess
import sys

import pytest

from tests.benchmarks._load import load_benchmark

ra = load_benchmark("run_all")


def fake_profiles(tmp_path):
    ok = tmp_path / "bench_ok.py"
    ok.write_text("import sys\nprint('figure 42 per second', sys.argv[1:])\n")
    bad = tmp_path / "bench_bad.py"
    bad.write_text("import sys\nprint('half a table')\nsys.exit(5)\n")
    return {"tiny": (ra.Bench("ok", str(ok), ("--n", "3"), "a fine one"),
                     ra.Bench("bad", str(bad), (), "a failing one"))}


def test_a_run_appends_one_section_with_command_date_commit_and_machine(tmp_path, capsys):
    results = tmp_path / "RESULTS.md"
    results.write_text("# Results\n\nearlier figures\n")
    code = ra.main(["--profile", "tiny", "--results", str(results)], fake_profiles(tmp_path))
    assert code == 1  # one benchmark failed
    text = results.read_text()
    assert text.startswith("# Results\n\nearlier figures\n\n## Benchmark suite, profile tiny: ")
    assert "`.venv/bin/python benchmarks/run_all.py --profile tiny --results" in text
    assert " UTC, commit " in text and "logical cores" in text and "numba " in text
    assert "2 benchmarks, 1 failed (bad)." in text
    assert "figure 42 per second ['--n', '3']" in text
    assert "half a table" in text and "**exit code 5**" in text
    assert not list(tmp_path.glob(".RESULTS.md.*"))  # no temporary file left
    # A second run adds a second section and keeps the first.
    ra.main(["--profile", "tiny", "--only", "ok", "--results", str(results)],
            fake_profiles(tmp_path))
    again = results.read_text()
    assert again.startswith(text) and again.count("## Benchmark suite") == 2
    assert "1 benchmarks, 0 failed." in again


def test_no_append_prints_and_writes_nothing(tmp_path, capsys):
    results = tmp_path / "RESULTS.md"
    code = ra.main(["--profile", "tiny", "--only", "ok", "--no-append", "--results",
                    str(results)], fake_profiles(tmp_path))
    assert code == 0 and not results.exists()
    assert "figure 42 per second" in capsys.readouterr().out


def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys):
    code = ra.main(["--profile", "tiny", "--only", "nope"], fake_profiles(tmp_path))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--only: nope not in profile tiny" in err[0]
    code = ra.main(["--profile", "tiny", "--results", str(tmp_path / "no" / "R.md")],
                   fake_profiles(tmp_path))
    assert code == 2 and "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("profile", sorted(ra.PROFILES))
def test_every_benchmark_of_the_real_profiles_accepts_its_arguments(profile):
    for bench in ra.PROFILES[profile]:
        path = ra.HERE / bench.script
        assert path.is_file(), bench.script
        text = path.read_text()
        if "argparse" not in text:
            assert not bench.args, bench.name  # a script without options gets none
            continue
        for arg in bench.args:
            if arg.startswith("--"):
                assert f'"{arg}"' in text, (bench.name, arg)  # an option the script defines
        # The real arguments plus --help: argparse converts each value it reads before it
        # reaches --help (a bad number fails), then prints the help and exits 0.
        out = subprocess.run([sys.executable, str(path), *bench.args, "--help"],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, (bench.name, out.stderr[-500:])
