"""Every bad parameter is rejected before any work, with an error naming it and its range."""

import math

import pytest

from taichi_shear.params import ParameterError, Params, apply_overrides, load_toml, parse_angle

BAD = [
    ({"contact": {"e": 0.0}}, "contact.e", "(0, 1]"),
    ({"contact": {"e": 1.2}}, "contact.e", "(0, 1]"),
    ({"contact": {"e_wall": -0.1}}, "contact.e_wall", "(0, 1]"),
    ({"contact": {"kn": 0.0}}, "contact.kn", "(0, inf)"),
    ({"scene": {"psi": 0.0}}, "scene.psi", "(0, pi/2)"),
    ({"scene": {"psi": "pi/2"}}, "scene.psi", "(0, pi/2)"),
    ({"scene": {"psi": 2.0}}, "scene.psi", "(0, pi/2)"),
    ({"scene": {"n": 6000}}, "scene.n", "more than fit between the walls"),
    ({"scene": {"n": -1}}, "scene.n", "[0, "),
    ({"scene": {"n": 3132.0}}, "scene.n", "integer"),
    ({"scene": {"kind": "couette"}}, "scene.kind", "one of"),
    ({"scene": {"h": 0.5}}, "scene.h", "[1, inf)"),
    ({"scene": {"lx": 2.0}}, "scene.lx", ">= 3.06"),
    ({"scene": {"kind": "box", "n": 5, "phi": 0.3}}, "scene.n", "3 neighbour-list radii"),
    ({"scene": {"flat_walls": "yes"}}, "scene.flat_walls", "boolean"),
    ({"run": {"steps_per_contact": 4.0}}, "run.steps_per_contact", "stability bound"),
    ({"run": {"dt": 0.001}}, "run.dt", "stability bound"),
    ({"run": {"skin": -0.01}}, "run.skin", "[0, 0.5]"),
    ({"run": {"precision": "f16"}}, "run.precision", "one of"),
    ({"run": {"arch": "tpu"}}, "run.arch", "one of"),
    ({"run": {"threads": 0}}, "run.threads", "[1, 1024]"),
    ({"run": {"mode": "serial", "arch": "gpu"}}, "run.mode", "CPU only"),
    ({"run": {"steps": "many"}}, "run.steps", "integer"),
    ({"run": {"bogus": 1}}, "run.bogus", "allowed:"),
    ({"physics": {}}, "[physics]", "allowed:"),
]


@pytest.mark.parametrize("data, name, allowed", BAD)
def test_bad_parameter_is_named_with_its_range(data, name, allowed):
    with pytest.raises(ParameterError) as info:
        Params.from_dict(data).validate()
    msg = str(info.value)
    assert name in msg and allowed in msg, msg


def test_defaults_are_the_paper_cell():
    p = Params().validate()
    assert p.scene.n == 3132 and p.scene.psi == pytest.approx(math.pi / 5)
    assert p.contact.kn == 2e5 and p.contact.e == 0.7
    assert p.contact.contact_time() / p.time_step() == pytest.approx(30.0)


def test_angles():
    assert parse_angle("pi/5", "x") == pytest.approx(math.pi / 5)
    assert parse_angle("2pi/5", "x") == pytest.approx(2 * math.pi / 5)
    assert parse_angle("0.2 pi", "x") == pytest.approx(0.2 * math.pi)
    assert parse_angle(0.5, "x") == 0.5
    with pytest.raises(ParameterError):
        parse_angle("half", "scene.psi")


def test_toml_and_overrides(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[scene]\npsi = "pi/3"\nn = 1000\n[contact]\ne = 0.8\n[run]\nsteps = 10\n')
    p = load_toml(str(f))
    apply_overrides(p, {"e": "0.92", "run.steps": "200", "flat_walls": "false"})
    p.validate()
    assert p.scene.psi == pytest.approx(math.pi / 3) and p.scene.n == 1000
    assert p.contact.e == 0.92 and p.run.steps == 200 and p.scene.flat_walls is False
    with pytest.raises(ParameterError, match="unknown parameter"):
        apply_overrides(p, {"colour": "red"})
    with pytest.raises(ParameterError, match="contact.e"):
        apply_overrides(p, {"e": "high"}).validate()
    bad = tmp_path / "bad.toml"
    bad.write_text("[scene\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_toml(str(bad))


def test_run_sections_cover_every_run_parameter_once_and_commands_take_the_schema():
    import argparse
    import dataclasses

    from taichi_shear.params import RUN_SECTIONS, RunParams, parameter_option

    names = [n for sec in RUN_SECTIONS.values() for n in sec]
    assert sorted(names) == sorted(f.name for f in dataclasses.fields(RunParams))
    assert len(names) == len(set(names))
    assert RunParams().section("backend") == {"arch": "cpu", "precision": "f64", "threads": 1,
                                              "team_watch": True, "mode": "auto",
                                              "kernels": "auto"}
    ap = argparse.ArgumentParser(exit_on_error=False)
    parameter_option(ap, "--threads", "run.threads")
    parameter_option(ap, "--view", "run.movie_view")
    assert ap.parse_args(["--threads", "2"]).threads == 2
    with pytest.raises(argparse.ArgumentError, match="run.threads = 0 is outside"):
        ap.parse_args(["--threads", "0"])
    with pytest.raises(argparse.ArgumentError, match="run.movie_view = 'top' is not allowed"):
        ap.parse_args(["--view", "top"])


def test_a_scene_file_written_from_params_reads_back_the_same():
    from taichi_shear.params import Params, load_toml, to_toml

    p = Params.from_dict({"scene": {"psi": "pi/3", "wall": "disordered", "init": "linear"},
                          "contact": {"e": 0.92, "e_wall": 0.8},
                          "run": {"steps": 123456, "live": True, "out": "a b/c"}}).validate()
    f = __import__("tempfile").mktemp(suffix=".toml")
    open(f, "w").write(to_toml(p))
    assert load_toml(f).validate().to_dict() == p.to_dict()


def test_a_saved_run_keeps_what_was_in_effect_when_it_was_made():
    """A run saved before a parameter existed gets the value it ran with (LEGACY_DEFAULTS: the
    engine before the free flight, off the position grid), and a saved simple-shear run that
    wrote every kind's scene parameters (before the kinds were told apart) still loads: the
    shear cell's placement and start had no effect on it."""
    old = Params.from_dict({"scene": {"kind": "simple_shear", "n": 500, "phi": 0.3}}).to_dict()
    del old["run"]["free_flight"]
    old["scene"].update({"init": "rest", "psi": "pi/5"})
    p = Params.from_saved(old).validate()
    assert p.run.free_flight is False
    assert p.scene.kind == "simple_shear" and p.scene.n == 500
    assert Params().run.free_flight is True  # a new run's default


@pytest.mark.parametrize("run, scene, lazy, want", [
    ({}, {}, True, 0.08),                                   # the free flight's lazy schedule
    ({"skin": 0.05}, {}, True, 0.05),                       # a skin given is kept
    ({"free_flight": False}, {}, False, 0.02),              # every sphere stepped
    ({"threads": 2}, {}, False, 0.02),                      # the team
    ({"mode": "parallel"}, {}, False, 0.02),
    ({"precision": "f32"}, {}, False, 0.02),
    ({}, {"lx": 3.1, "n": 100}, True, 0.02),                # 3 cells of 1.08 d do not fit
    ({}, {"kind": "box", "n": 400, "phi": 0.2}, True, 0.08),
    ({}, {"kind": "simple_shear", "n": 400, "phi": 0.2, "shear_rate": 0.5}, False, 0.02),
])
def test_the_automatic_skin_follows_the_schedule(run, scene, lazy, want):
    """run.skin = 0 (the default) resolves to the free flight's skin where its lazy schedule
    runs and the cell's grid takes it, else to the step-by-step skin (the simple-shear box
    slides: no lazy schedule)."""
    from taichi_shear.params import FREE_FLIGHT_SKIN, STEP_SKIN

    assert (FREE_FLIGHT_SKIN, STEP_SKIN) == (0.08, 0.02)
    p = Params.from_dict({"scene": scene, "run": run}).validate()
    assert Params().run.skin == 0.0
    assert p.list_skin() == want
    assert p.lazy_schedule() == lazy


def test_the_kernels_build_follows_the_run_size_and_taichis_variable(monkeypatch):
    """run.kernels = auto: Taichi's optimisations only above QUICK_BUILD_WORK sphere-steps;
    an explicit choice holds; TI_ADVANCED_OPTIMIZATION, where set, decides."""
    from taichi_shear.params import QUICK_BUILD_WORK, Params

    def build(steps, kernels="auto", n=3132):
        return Params.from_dict({"scene": {"n": n}, "run": {"steps": steps,
                                                            "kernels": kernels}}).validate()

    monkeypatch.delenv("TI_ADVANCED_OPTIMIZATION", raising=False)
    edge = int(QUICK_BUILD_WORK // 3132)
    assert not build(edge).optimised_kernels()
    assert build(edge + 1).optimised_kernels()
    assert build(60000, "full").optimised_kernels()
    assert not build(10**9, "quick").optimised_kernels()
    monkeypatch.setenv("TI_ADVANCED_OPTIMIZATION", "1")
    assert build(100, "quick").optimised_kernels()
    monkeypatch.setenv("TI_ADVANCED_OPTIMIZATION", "0")
    assert not build(10**9, "full").optimised_kernels()
    with pytest.raises(Exception, match="run.kernels"):
        build(100, "fast")


def test_integers_from_the_command_line_are_read_exactly():
    """An integer flag is read by int(), at any size: the documented largest seed is taken,
    one above it is refused by the range check naming the very number, 2^53 + 1 keeps its last
    digit; a float form is taken only where it is exact (1e6), else refused with a message."""
    import argparse

    from taichi_shear.params import ParameterError, parameter_option

    ap = argparse.ArgumentParser(exit_on_error=False)
    parameter_option(ap, "--seed", "scene.seed")
    parameter_option(ap, "--steps", "run.steps")
    assert ap.parse_args(["--seed", "9223372036854775807"]).seed == 2**63 - 1
    assert ap.parse_args(["--seed", "9007199254740993"]).seed == 2**53 + 1
    assert ap.parse_args(["--steps", "1e6"]).steps == 10**6
    with pytest.raises(argparse.ArgumentError, match="9223372036854775808 is outside"):
        ap.parse_args(["--seed", "9223372036854775808"])
    with pytest.raises((argparse.ArgumentError, ParameterError), match="full digits"):
        ap.parse_args(["--seed", "1e17"])
    with pytest.raises((argparse.ArgumentError, ParameterError), match="an integer"):
        ap.parse_args(["--steps", "2.5"])
