"""``delta-core`` against hostile input: one process per case class, every case a typed
refusal (exit 2, one line, no traceback, no file content), in bounded time, with the
existing output files untouched."""
from __future__ import annotations

from pathlib import Path

from hostile_cli import assert_refused, run_cases
from hostile_files import CASES_ALL, secret_free

MOD = "delta_core.cli"


def test_every_hostile_robot_and_gains_file_is_refused(hostile):
    cases = [["ik", "--robot", hostile[c], "--point", "0", "0", "-0.7"] for c in CASES_ALL]
    cases += [["simulate", "--robot", "3rus", "--controller", "pd", "--gains", hostile[c], "--duration", "0.01",
               "--from", "0"] for c in CASES_ALL]
    cases += [["study", hostile[c], "--out", "/nonexistent/never-written", "--scheduler", "serial"]
              for c in ("fifo", "dev_zero", "directory", "alias_bomb", "duplicate_key", "secret_bad_yaml",
                        "secret_lines", "binary", "oversized")]
    for r in run_cases(MOD, cases, timeout=120):
        assert_refused(r)
        assert secret_free(r["stderr"]), r["stderr"]


def test_requests_for_unbounded_work_are_refused_naming_the_limit(tmp_path):
    out = str(tmp_path / "x.csv")
    cases = [
        ["trajectory", "--robot", "3rus", "--path", "reference", "--rate", "1e12", "--out", out],
        ["trajectory", "--robot", "3rus", "--path", "circle", "--radius", "0.05", "--period", "1",
         "--duration", "1e300", "--rate", "1e300", "--out", out],
        ["trajectory", "--robot", "3rus", "--path", "line", "--to", "0", "0", "-0.6", "--duration", "1e9",
         "--out", out],
        ["simulate", "--robot", "3rus", "--controller", "pd", "--rate", "1e12"],
        ["simulate", "--robot", "3rus", "--controller", "pd", "--duration", "1e9"],
        ["compare-controllers", "--robot", "3rus", "--rate", "1e12", "--out", str(tmp_path)],
    ]
    for r in run_cases(MOD, cases, timeout=60):
        assert_refused(r, words=("limit",))
    assert not Path(out).exists()


def _velocity_csv(path: Path, v: str) -> str:
    rows = "".join(f"{k * 0.01!r},0,0,-0.7,{v},0,0,0,0,0\n" for k in range(20))
    path.write_text("t,x,y,z,dx,dy,dz,ddx,ddy,ddz\n" + rows)
    return str(path)


def test_hostile_trajectory_csv_files_are_refused_and_the_output_kept(hostile, tmp_path):
    out = tmp_path / "tau.csv"
    out.write_text("the previous result\n")
    files = [hostile[c] for c in ("fifo", "dev_zero", "directory", "binary", "latin1", "missing",
                                  "secret_lines", "oversized")]
    files += [_velocity_csv(tmp_path / "fast.csv", "1e300"), _velocity_csv(tmp_path / "nan.csv", "nan")]
    cases = [["inverse-dynamics", "--robot", "3rus", "--model", m, "--trajectory", f, "--out", str(out)]
             for f in files for m in ("1", "2")]
    results = run_cases(MOD, cases, timeout=120)
    for r in results:
        assert_refused(r)
        assert secret_free(r["stderr"]), r["stderr"]
    fast = [r for r in results if "fast.csv" in str(r["argv"])]
    assert all("not finite" in r["stderr"] and "sample 0" in r["stderr"] for r in fast), fast
    assert out.read_text() == "the previous result\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fast.csv", "nan.csv", "tau.csv"]


def test_a_write_that_fails_half_way_keeps_the_old_files(tmp_path):
    """RLIMIT_FSIZE makes every write past 64 kB fail (EFBIG), as a full disk would."""
    out, png = tmp_path / "ref.csv", tmp_path / "ref.png"
    out.write_text("old csv\n")
    png.write_bytes(b"old png")
    cases = [["trajectory", "--robot", "3rus", "--path", "reference", "--out", str(out)],
             ["trajectory", "--robot", "3rus", "--path", "reference", "--rate", "10", "--out",
              str(tmp_path / "small.csv"), "--plot", str(png)]]
    # (simulate and inverse-dynamics write through the same write_columns; they are left out here
    # because numba's cache files would hit the same file-size limit first)
    results = run_cases(MOD, cases, timeout=120, env={"HOSTILE_FSIZE": str(64 << 10)})
    for r in results:
        assert_refused(r, words=("cannot be written",))
    assert out.read_text() == "old csv\n" and png.read_bytes() == b"old png"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ref.csv", "ref.png", "small.csv"]
