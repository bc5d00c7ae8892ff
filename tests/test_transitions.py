"""State changes ([[hypotheses.transitions]]): switch times against their laws, the drift after a switch
against the analytic displacement (uniform wind, zero current), determinism, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import check, incident_head

from tisearch.search import transitions as tr
from tisearch.search.transitions import Rule

pytestmark = pytest.mark.usefixtures("cpu_f64")


def _windage(w):
    def draw(n, rng):
        coef = np.zeros((n, 5))
        coef[:, 0] = w
        return coef, np.ones(n, np.int8)
    return draw


def _uniform(u, v):
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid

    grid = Grid(-1000e3, -1000e3, 10e3, 200, 200)
    return FlowField.from_function(grid, [0.0], lambda x, y, t: (np.full_like(x, u), np.full_like(y, v)))


def test_fraction_switched_by_t_is_one_minus_exp_of_minus_rate_t():
    n, rate = 200000, 0.1 / 3600.0
    key = np.random.default_rng(3).integers(0, 2**32, n, dtype=np.uint32)
    rule = Rule("small-boat", (("life-raft-4-14", 1.0),), rate_per_s=rate, origin_s=-2 * 3600.0)
    at = rule.switch_times(key)
    for hours in (1.0, 6.0, 24.0, 72.0):
        t = -2 * 3600.0 + hours * 3600.0
        frac, want = np.mean(at <= t), -np.expm1(-rate * hours * 3600.0)
        assert abs(frac - want) < 4 * np.sqrt(want * (1 - want) / n), (hours, frac, want)


def test_new_classes_split_by_their_fractions():
    n = 100000
    key = np.random.default_rng(4).integers(0, 2**32, n, dtype=np.uint32)
    rule = Rule("small-boat", (("life-raft-4-14", 0.7), ("person-in-water", 0.3)), after_s=3600.0)
    frac = np.bincount(rule.new_class(key), minlength=2) / n
    assert abs(frac[0] - 0.7) < 4 * np.sqrt(0.21 / n)


def test_a_particles_switch_time_depends_on_its_key_alone():
    key = np.random.default_rng(5).integers(0, 2**32, 1000, dtype=np.uint32)
    rule = Rule("small-boat", (("life-raft-4-14", 1.0),), rate_per_s=1e-4)
    assert np.array_equal(rule.switch_times(key)[100:200], rule.switch_times(key[100:200]))
    assert np.array_equal(rule.switch_times(key), rule.switch_times(key.copy()))
    assert not np.array_equal(rule.switch_times(key, 0), rule.switch_times(key, 1))  # rules draw apart


def test_fixed_time_switch_gives_the_new_class_displacement_after_it():
    """Zero current, uniform wind W north: 2 % windage for 5 h, then 4 %: y = W (0.02 * 5 h + 0.04 * (T - 5 h))."""
    from tisearch.search.drift import Drifter, Particles

    W, T, t_sw = 10.0, 12 * 3600.0, 5 * 3600.0
    dr = Drifter(_uniform(0.0, 0.0), "rk4", 3600.0, wind=_uniform(0.0, W))
    n = 50
    key = np.arange(n, dtype=np.uint32)
    sched = tr.schedule(key, [(0, n, (Rule("a", (("b", 1.0),), at_s=t_sw),), "a")],
                        lambda name: _windage(0.04))
    p = tr.attach(Particles(np.zeros(n), np.zeros(n), coef=_windage(0.02)(n, None)[0], key=key), sched)
    assert not sched.done.any()
    tr.advance(dr, [p], 0.0, T)
    assert sched.done.all()
    np.testing.assert_allclose(p.y, W * (0.02 * t_sw + 0.04 * (T - t_sw)), rtol=0, atol=1e-6)
    np.testing.assert_allclose(p.x, 0.0, atol=1e-9)
    # a switch inside a step takes effect at the next step boundary (step resolution)
    sched = tr.schedule(key, [(0, n, (Rule("a", (("b", 1.0),), at_s=t_sw - 1800.0),), "a")],
                        lambda name: _windage(0.04))
    q = tr.attach(Particles(np.zeros(n), np.zeros(n), coef=_windage(0.02)(n, None)[0], key=key), sched)
    tr.advance(dr, [q], 0.0, T)
    np.testing.assert_allclose(q.y, p.y, rtol=0, atol=1e-6)


def test_rate_switches_drift_between_the_two_classes():
    """Each particle's displacement is W (a t_i + b (T - t_i)) for its own switch time t_i, on the step grid."""
    from tisearch.search.drift import Drifter, Particles

    W, T, step = 10.0, 24 * 3600.0, 3600.0
    dr = Drifter(_uniform(0.0, 0.0), "euler", step, wind=_uniform(0.0, W))
    n = 400
    key = np.random.default_rng(9).integers(0, 2**32, n, dtype=np.uint32)
    rule = Rule("a", (("b", 1.0),), rate_per_s=0.1 / 3600.0)
    sched = tr.schedule(key, [(0, n, (rule,), "a")], lambda name: _windage(0.04))
    p = tr.attach(Particles(np.zeros(n), np.zeros(n), coef=_windage(0.02)(n, None)[0], key=key), sched)
    tr.advance(dr, [p], 0.0, T)
    t_i = np.minimum(np.ceil(rule.switch_times(key) / step) * step, T)
    np.testing.assert_allclose(p.y, W * (0.02 * t_i + 0.04 * (T - t_i)), rtol=0, atol=1e-6)


def test_without_a_schedule_advance_is_the_drift_bit_for_bit():
    from tisearch.search.drift import Drifter, Particles

    dr = Drifter(_uniform(0.1, -0.05), "rk4", 3600.0, wind=_uniform(3.0, 4.0), diffusivity_m2s=5.0)
    coef = _windage(0.03)(20, None)[0]
    a = Particles(np.zeros(20), np.zeros(20), coef=coef)
    b = a.copy()
    dr.advance(a, 0.0, 36 * 3600.0)
    tr.advance(dr, [b], 0.0, 36 * 3600.0)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y)


def test_mixture_prior_schedules_only_the_from_class_of_its_hypothesis():
    from tisearch.ocean.plane import Plane
    from tisearch.search.prior import Component, MixturePrior

    rule = Rule("small-boat", (("life-raft-4-14", 0.7), ("person-in-water", 0.3)), after_s=6 * 3600.0,
                origin_s=-3600.0)
    c = Component("datum", 1.0, lon=106.5, lat=-31.0, sigma_major_m=5e3, sigma_minor_m=5e3,
                  objects=((None, 0.5), (None, 0.5)), object_names=("small-boat", "person-in-water"),
                  transitions=(rule,))
    d = Component("datum", 1.0, lon=106.5, lat=-31.0, sigma_major_m=5e3, sigma_minor_m=5e3)
    prior = MixturePrior([c, d], Plane(106.5, -31.0))
    key = np.arange(3000, dtype=np.uint32)
    s = prior.state_changes(key, 1000)  # three realizations of 1000
    for r in range(3):
        at = s.at_s[1000 * r:1000 * (r + 1)]
        assert np.all(at[:250] == 5 * 3600.0) and np.all(np.isinf(at[250:]))
    assert MixturePrior([d], prior.plane).state_changes(key, 1000) is None


# ----------------------------------------------------------------------------- the scenario and bad input

BASE = incident_head() + """
[[hypotheses]]
kind = "datum"
lon_deg = 106.5
lat_deg = -31.0
error_km = 5.0
time_start = 2014-03-20T04:00:00Z
object = "small-boat"
"""

OK = '[[hypotheses.transitions]]\nfrom_class = "small-boat"\nto_class = "life-raft-4-14:0.7, person-in-water:0.3"\n'


def test_scenario_transitions_resolve_show_and_round_trip(tmp_path, capsys):
    from tisearch.cli import main
    from tisearch.config import hypotheses as hy
    from tisearch.config.scenario import load_scenario, to_toml

    p = tmp_path / "ok.toml"
    p.write_text(BASE + OK + "rate_per_h = 0.25\n")
    s = load_scenario(p)
    (t,) = s.hypotheses[0].transitions
    assert (t.from_class, t.rate_per_h) == ("small-boat", 0.25)
    q = tmp_path / "resolved.toml"
    q.write_text(to_toml(s))
    assert load_scenario(q) == s
    (rule,) = hy.rules(s.hypotheses[0], -4 * 3600.0, lambda t: 0.0)
    assert rule.rate_per_s == pytest.approx(0.25 / 3600.0) and rule.origin_s == -4 * 3600.0
    assert main(["show", str(p)]) == 0
    assert "small-boat -> life-raft-4-14:0.7, person-in-water:0.3 at 0.25 per hour" in capsys.readouterr().out


@pytest.mark.usefixtures("cpu_env")
@pytest.mark.parametrize("extra, field, expected", [
    (OK, "hypotheses[0].transitions[0].after_h", "exactly one of"),
    (OK + "after_h = 1\nrate_per_h = 0.1\n", "hypotheses[0].transitions[0].rate_per_h", "exactly one of"),
    (OK + "after_h = -1\n", "hypotheses[0].transitions[0].after_h", ">= 0"),
    (OK + "rate_per_h = 0\n", "hypotheses[0].transitions[0].rate_per_h", "rate"),
    (OK + "at = 2014-03-20T03:00:00Z\n", "hypotheses[0].transitions[0].at", "after time_start"),
    (OK.replace('from_class = "small-boat"', 'from_class = "person-in-water"') + "after_h = 1\n",
     "hypotheses[0].transitions[0].from_class", "object classes"),
    (OK.replace("life-raft-4-14:0.7", "small-boat:0.7") + "after_h = 1\n", "hypotheses[0].transitions[0].to_class",
     "no chains"),
    (OK.replace("life-raft-4-14:0.7", "dinghy:0.7") + "after_h = 1\n", "hypotheses[0].transitions[0].to_class",
     "leeway classes"),
])
def test_bad_transitions_one_line_exit_2_nothing_written(capsys, tmp_path, extra, field, expected):
    p = tmp_path / "bad.toml"
    p.write_text(BASE + extra)
    check(capsys, tmp_path, ["run", p, "--out", tmp_path / "out", "--no-progress"], "bad.toml", field, expected)
    assert not (tmp_path / "out").exists()


ENGINE = BASE.replace('object = "small-boat"', 'object = "small-boat:0.5, person-in-water:0.5"').replace(
    "[search]", "[drift]\ntracers = 400\ndiffusivity_m2s = 2.0\n[search]") + OK + "at = 2014-03-20T13:30:00Z\n"


def test_the_engine_switches_the_from_class_at_its_time_as_a_cut_drift_does(tmp_path):
    """The run's tracers: the small boats' half takes its new classes at 13:30 (5.5 h after splash.time), on
    the 1 h step grid at 14:00; the same as drifting a copy without state changes to 14:00, giving it the new
    coefficients and drifting on (to rounding: the pieces differ); the persons in the water never change."""
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario
    from tisearch.search.engine import Simulation

    p = tmp_path / "engine.toml"
    p.write_text(ENGINE)
    setup, _ = build_setup(load_scenario(p), strategies=("mdsmc",))
    sim = Simulation(setup)
    a = sim.initial_tracers()
    sched = tr.schedule_of(a)
    assert sched is not None and np.all(sched.at_s[:200] == 5.5 * 3600.0) and np.all(np.isinf(sched.at_s[200:]))
    b = a.copy()  # no schedule: the independent path
    assert tr.schedule_of(b) is None
    before, before_y = a.coef.copy(), a.y.copy()
    sim.drift_tracers(a, 0.0, 5.0 * 3600.0)
    assert np.array_equal(a.coef, before)
    sim.drift_tracers(a, 5.0 * 3600.0, 9.0 * 3600.0)
    assert np.array_equal(a.coef[:200], sched.coef[:200]) and np.array_equal(a.coef[200:], before[200:])
    assert not np.array_equal(sched.coef[:200], before[:200])
    sim.drifter.advance(b, 0.0, 6.0 * 3600.0)
    b.coef[:200], b.sign[:200] = sched.coef[:200], sched.sign[:200]
    sim.drifter.advance(b, 6.0 * 3600.0, 9.0 * 3600.0)
    # the engine's drift stops at 5 h (its caller's) and 6 h (the switch): the same drift up to rounding
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-6)
    assert np.abs(a.y[:200] - before_y[:200]).max() > 1.0  # and the boats did move


def test_the_drift_job_drifts_the_searchs_tracers_with_their_state_changes(tmp_path):
    """`drift SCENARIO` on a case with hypotheses and a state change: its tracers at --until are the run's."""
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs.drift import drift_scenario
    from tisearch.search.engine import Simulation

    p = tmp_path / "engine.toml"
    p.write_text(ENGINE)
    sc = load_scenario(p)
    res = drift_scenario(sc, np.datetime64("2014-03-20T17:00:00", "ns"), tmp_path / "out", log=lambda m: None)
    setup, _ = build_setup(sc, strategies=("mdsmc",))
    sim = Simulation(setup)
    a = sim.drift_tracers(sim.initial_tracers(), 0.0, 9 * 3600.0)
    assert tr.schedule_of(a).done[:200].all()
    lon, lat = setup.plane.inverse(a.x, a.y)
    np.testing.assert_allclose(res["lonlat"][0], lon, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res["lonlat"][1], lat, rtol=0, atol=1e-9)


def test_release_before_the_start_drifts_with_the_class_of_each_step():
    """A particle released 6 h before the start, switching 4 h before it: 2 h of 2 % windage, then 4 h of 4 %
    (uniform wind W north, still water); a share of the schedule (take) drifts its own rows alike."""
    from tisearch.search.drift import Drifter
    from tisearch.search.prior import release_at_start

    W, n = 10.0, 6
    dr = Drifter(_uniform(0.0, 0.0), "rk4", 3600.0, wind=_uniform(0.0, W))
    key = np.arange(n, dtype=np.uint32)
    sched = tr.schedule(key, [(0, n, (Rule("a", (("b", 1.0),), at_s=-4 * 3600.0),), "a")],
                        lambda name: _windage(0.04))
    streams = {"coef": _windage(0.02)(n, None)[0], "sign": np.ones(n, np.int8), "key": key}
    t = np.full(n, -6 * 3600.0)
    out = release_at_start(np.zeros((n, 2)), t, streams, dr, 3600.0, sched)
    np.testing.assert_allclose(out[:, 1], W * (0.02 * 2 + 0.04 * 4) * 3600.0, rtol=0, atol=1e-6)
    assert not sched.done.any() and np.all(streams["coef"][:, 0] == 0.02)  # the caller's are not changed
    half = release_at_start(np.zeros((3, 2)), t[:3], {k: v[:3] for k, v in streams.items()}, dr, 3600.0,
                            sched.take(np.arange(3)))
    np.testing.assert_allclose(half, out[:3], rtol=0, atol=1e-9)
