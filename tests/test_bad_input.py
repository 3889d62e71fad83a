"""Bad input, tried widely: for every command, seeded random bad values of every flag, and
truncated, NaN-filled and shape-changed files in every input slot (a scene file, a checkpoint,
a state to export, a profile to plot, snapshots to render, a sweep file), each give exit 2 and
one error line, never a traceback.

The commands run in this process (``taichi_shear.cli.main``): a refusal comes before any kernel
is made, so each case costs milliseconds; over 500 cases run.  The generator is seeded, so a
failure names a case that reproduces."""

import contextlib
import dataclasses
import io as stdio
import shutil
import subprocess
import sys

import numpy as np
import pytest

from taichi_shear.cli import main
from taichi_shear.export import STATE_KEYS
from taichi_shear.params import SECTIONS, field_index

SEED = 20261224
SMALL = ["--n", "300", "--lx", "8", "--lz", "6", "--h", "6", "--init", "linear",
         "--init_fluct", "0.1", "--series_every", "500", "--profile_every", "500",
         "--checkpoint_every", "1000", "--progress", "false", "--figures", "false"]


def bad_values(rng, f) -> list[str]:
    """Text values the field ``f`` must refuse: outside its range, of the wrong type, not a
    number, one of no choices; seven to nine drawn at random per field (fewer where the pool
    is smaller)."""
    m = f.metadata
    pool = ["", "abc", "1,5", "0x10", "[1]"]
    if m["choices"]:
        pool += ["bogus", str(m["choices"][0]).upper() + "x"]
    elif m["kind"] is bool:
        pool += ["maybe", "2", "yes please"]
    elif m["kind"] in (int, float, "angle"):
        pool += ["nan", "inf", "-inf", "1e400"]
        if m["kind"] is int:
            pool += ["2.5", "1e-3"]
        if m["lo"] is not None:
            lo = float(m["lo"])
            pool += [repr(lo) if m["lo_open"] else repr(lo - max(1.0, abs(lo))),
                     repr(lo - 1e6 - abs(lo))]
        if m["hi"] is not None:
            hi = float(m["hi"])
            pool += [repr(hi) if m["hi_open"] else repr(hi + max(1.0, abs(hi)) * 10)]
    else:
        return []  # a path or text: any value is a value
    if m["optional"]:
        pool = [v for v in pool if v.lower() not in ("none", "")]
    k = min(len(pool), int(rng.integers(7, 10)))
    return list(rng.choice(pool, size=k, replace=False))


def param_cases(rng):
    cases = []
    for name, (sec, f) in field_index().items():
        for value in bad_values(rng, f):
            # the bad flag last: where it is --steps or --out itself, it is the one taken
            cases.append(("run", ["--steps", "0", "--out", "unused", f"--{name}", value]))
    return cases


def other_command_cases(rng):
    cases = []
    bad_num = ["abc", "nan", "-1", "0", "1e400", "", "-5"]
    for value in rng.choice(bad_num, size=4, replace=False):
        cases.append(("ekt", ["--e", str(value), "--out", "unused"]))
        cases.append(("ekt", ["--nu", str(value), "--out", "unused"]))
        cases.append(("ekt", ["--H", str(value), "--out", "unused"]))
    for value in ("abc", "-1", "0", "2", "1e400", "pi", "-pi/5"):
        cases.append(("ekt", ["--psi", value, "--out", "unused"]))
    cases.append(("ekt", ["--bc", "bogus", "--out", "unused"]))
    cases.append(("ekt", ["--sweep", "0.5,abc", "--out", "unused"]))
    for flag in ("--steps", "--equil", "--repeats", "--n", "--busy", "--check-steps"):
        for value in rng.choice(["-1", "abc", "2.5", "0", "99999999999"], size=2,
                                replace=False):
            if value == "0" and flag in ("--equil", "--busy"):
                value = "-3"
            cases.append(("bench", [flag, str(value), "--no-lammps"]))
    cases.append(("bench", ["--sizes", "1,abc", "--scaling"]))
    cases.append(("bench", ["--sizes", "0", "--scaling"]))
    cases.append(("bench", ["--threads", "0"]))
    for value in ("-1", "65536", "abc", "1e3"):
        cases.append(("view", ["/nonexistent-folder", "--port", value]))
    cases.append(("view", ["/nonexistent-folder"]))
    cases.append(("sweep", ["/nonexistent/sweep.toml"]))
    cases.append(("sweep", ["unused.toml", "--jobs", "0"]))
    cases.append(("export", ["/nonexistent/state.npz", "--lammps", "unused.data"]))
    cases.append(("plot", ["/nonexistent-folder"]))
    cases.append(("movie", ["/nonexistent-folder"]))
    cases.append(("frobnicate", []))
    return cases


def run_main(argv):
    """(exit code, stdout, stderr) of the command line ``argv`` run here."""
    out, err = stdio.StringIO(), stdio.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse's own refusals
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def assert_refused(argv, codes=(2,)):
    rc, out, err = run_main(argv)
    text = out + err
    assert rc in codes, (argv, rc, text)
    assert "Traceback" not in text, (argv, text)
    errors = [ln for ln in err.splitlines() if "error" in ln]
    assert len(errors) == 1, (argv, err)


def test_bad_flags_of_every_command_are_refused_in_one_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rng = np.random.default_rng(SEED)
    cases = param_cases(rng) + other_command_cases(rng)
    assert len(cases) >= 500
    for command, args in cases:
        assert_refused([command, *args])
    assert not (tmp_path / "unused").exists()  # nothing was made for a refused run


# ---------------------------------------------------------------------- files in every slot
@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished run with a checkpoint, profiles and two snapshots."""
    out = tmp_path_factory.mktemp("bad_input") / "run"
    r = subprocess.run([sys.executable, "-m", "taichi_shear.cli", "run", *SMALL, "--steps",
                        "2000", "--snapshot_every", "1000", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out


NAN_SAFE = {"m_history_slip_bottom", "m_history_slip_top", "m_history_T", "m_profile_T"}
"""Entries that may hold NaN by definition (an empty slice's T; a one-slice run's slips)."""


def spoil_npz(path, rng, how, read=None):
    """Spoil one array of an .npz file: truncate the file, fill an array with NaN, or drop
    rows or a column of it; ``read``: the entries the command reads (default: all)."""
    if how == "truncate":
        data = path.read_bytes()
        path.write_bytes(data[: int(rng.integers(0, len(data) - 1))])
        return
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    text_key = "meta" if "meta" in arrays else "header"
    names = sorted(k for k, v in arrays.items() if k != text_key and v.dtype.kind == "f"
                   and v.size and k not in NAN_SAFE and not k.startswith("m_history")
                   and not k.endswith("_err")  # an error bar may be NaN: too few blocks
                   and (read is None or k in read))
    if how == "nan":
        key = names[int(rng.integers(len(names)))]
        a = arrays[key].copy()
        a.flat[int(rng.integers(a.size))] = np.nan
        arrays[key] = a
    else:  # a shape changed: rows dropped, or a column
        shaped = sorted(k for k, v in arrays.items() if k != text_key and v.ndim >= 1
                        and len(v) >= 2 and not k.startswith("m_history")
                        and (read is None or k in read))
        key = shaped[int(rng.integers(len(shaped)))]
        a = arrays[key]
        arrays[key] = a[:, :-1] if (a.ndim == 2 and rng.integers(2)) else a[:-1]
    np.savez(path, **arrays)


def test_spoiled_files_in_every_slot_are_refused_in_one_line(finished, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rng = np.random.default_rng(SEED + 1)
    n = 0
    for k in range(36):
        how = ("truncate", "nan", "shape")[k % 3]
        run = tmp_path / f"run{k}"
        shutil.copytree(finished, run)
        spoil_npz(run / "checkpoint.npz", rng, how)
        assert_refused(["run", "--resume", str(run), "--steps", "3000"])
        spoil_npz(run / "final_state.npz", rng, how, read=STATE_KEYS)
        assert_refused(["export", str(run / "final_state.npz"), "--lammps",
                        str(run / "out.data")])
        assert not (run / "out.data").exists()
        spoil_npz(run / "profile.npz", rng, how)
        assert_refused(["plot", str(run)])
        n += 3
    assert n >= 100


def test_spoiled_scene_and_sweep_files_are_refused_in_one_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rng = np.random.default_rng(SEED + 2)
    good_scene = ('[scene]\nkind = "shear"\nn = 300\nlx = 8.0\n[contact]\ne = 0.7\n'
                  '[run]\nsteps = 100\nout = "unused"\n')
    good_sweep = ('results = "unused"\n[base]\nscene = { n = 300 }\n[[case]]\nname = "a"\n'
                  'contact = { e = 0.7 }\n')
    spoilers = [
        lambda t: t[: int(rng.integers(1, len(t) - 1))] + "= = =",
        lambda t: t.replace("0.7", '"seven"'),
        lambda t: t.replace("300", "-3"),
        lambda t: t + "\n[bogus]\nx = 1\n",
        lambda t: t.replace("e = 0.7", "e = nan"),
        lambda t: t.replace("300", "3.5"),
        lambda t: "\0\1\2" + t,
    ]
    for k, spoil in enumerate(spoilers):
        scene = tmp_path / f"scene{k}.toml"
        scene.write_text(spoil(good_scene))
        assert_refused(["run", str(scene)])
        sweep = tmp_path / f"sweep{k}.toml"
        sweep.write_text(spoil(good_sweep))
        assert_refused(["sweep", str(sweep)])
    assert not (tmp_path / "unused").exists()


def test_spoiled_snapshots_are_refused_in_one_line(finished, tmp_path):
    """A truncated, NaN-filled or shorter frame: refused, and no movie left behind."""
    rng = np.random.default_rng(SEED + 3)
    for how in ("truncate", "nan", "shape"):
        run = tmp_path / how
        shutil.copytree(finished, run)
        frame = sorted((run / "snapshots").glob("frame_*.xyz"))[-1]
        lines = frame.read_text().splitlines()
        if how == "truncate":
            text = frame.read_text()
            frame.write_text(text[: int(rng.integers(1, len(text) // 2))])
        elif how == "nan":
            row = 2 + int(rng.integers(len(lines) - 2))
            parts = lines[row].split()
            parts[1] = "nan"
            lines[row] = " ".join(parts)
            frame.write_text("\n".join(lines) + "\n")
        else:
            frame.write_text("\n".join([str(int(lines[0]) - 5), *lines[1:-5]]) + "\n")
        r = subprocess.run([sys.executable, "-m", "taichi_shear.cli", "movie", str(run),
                            "--size", "320x240"], capture_output=True, text=True, timeout=300)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert len([ln for ln in r.stderr.splitlines() if "error" in ln]) == 1, r.stderr
        assert not list(run.glob("*.mp4")) and not list(run.glob(".tmp-*"))


def test_the_generator_covers_every_parameter():
    """Every numeric, boolean or choice parameter gets at least two bad values."""
    rng = np.random.default_rng(SEED)
    for sec in SECTIONS.values():
        for f in dataclasses.fields(sec):
            vals = bad_values(rng, f)
            assert f.metadata["kind"] is str and not f.metadata["choices"] or len(vals) >= 2, f
