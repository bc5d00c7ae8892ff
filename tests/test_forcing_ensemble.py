"""Forcing ensembles (tisearch.search.forcing): shares by weight, each through its own flow."""

import numpy as np
import pytest

from tisearch.errors import InputError
from tisearch.ocean.flow import FlowField
from tisearch.ocean.plane import Grid
from tisearch.search.drift import Drifter, Particles
from tisearch.search.forcing import EnsembleDrifter, Member, member_of

pytestmark = pytest.mark.usefixtures("cpu_f64")

N, DX = 64, 5000.0
T_S = 6 * 3600.0


def _grid():
    return Grid(-N * DX / 2, -N * DX / 2, DX, N, N)


def _uniform(u, v, times=(0.0, 86400.0)):
    g = _grid()
    shape = (len(times), g.ny, g.nx)
    return FlowField.from_arrays(g, times, np.full(shape, u), np.full(shape, v))


def _cloud(n, seed=3):
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 2000.0, n), rng.normal(0.0, 2000.0, n)


def test_member_of_is_largest_remainder_interleaved():
    m = member_of([0.7, 0.2, 0.1], 11)  # 7.7, 2.2, 1.1 -> 7, 2, 1 and the one left to the largest remainder
    assert np.array_equal(np.bincount(m, minlength=3), [8, 2, 1])
    with pytest.raises(ValueError):
        member_of([1.0, 0.0], 10)
    # every contiguous block (a hypothesis' tracers, an object class) is shared by weight too, within a few
    w = np.array([2.0, 1.0, 1.0])
    m = member_of(w, 5000)
    assert np.array_equal(np.bincount(m), [2500, 1250, 1250])
    for a, b in [(0, 300), (1234, 1901), (4000, 5000), (17, 4321)]:
        counts = np.bincount(m[a:b], minlength=3)
        assert np.all(np.abs(counts - (b - a) * w / w.sum()) <= 3), (a, b, counts)


def test_two_uniform_sources_mean_displacement_and_lobes():
    u1, u2 = np.array([0.5, 0.0]), np.array([0.0, -0.3])
    w1, w2 = 0.7, 0.3
    ens = EnsembleDrifter([Member(_uniform(*u1), weight=w1), Member(_uniform(*u2), weight=w2)], "rk4", 600.0)
    n = 1001
    x0, y0 = _cloud(n)
    p = Particles(x0, y0)
    member = ens.member_of(n)
    ens.advance(p, member, 0.0, T_S)
    shares = np.bincount(member, minlength=2)
    assert list(shares) == [701, 300]  # 700.7 and 300.3: the remainder to the first
    d = np.stack([p.x - x0, p.y - y0], axis=1)
    expect = (shares[0] * u1 + shares[1] * u2) / n * T_S  # w1 u1 t + w2 u2 t with the integer shares
    assert np.allclose(d.mean(axis=0), expect, rtol=0, atol=1e-6)
    assert np.allclose(d.mean(axis=0), (w1 * u1 + w2 * u2) * T_S, rtol=0, atol=abs(u1 - u2).max() * T_S / n)
    # the lobes: every particle moved by exactly its member's u t, and each lobe holds its member's share
    lobe1 = np.all(np.abs(d - u1 * T_S) < 1e-6, axis=1)
    lobe2 = np.all(np.abs(d - u2 * T_S) < 1e-6, axis=1)
    assert lobe1.sum() == 701 and lobe2.sum() == 300 and not np.any(lobe1 & lobe2)
    assert np.array_equal(lobe1, member == 0)


def test_one_member_weight_one_equals_the_plain_drifter_bit_for_bit():
    g = _grid()

    def swirl(x, y, t):
        return -y * 2e-5 * (1 + t / 86400.0), x * 2e-5

    flow = FlowField.from_function(g, np.linspace(0.0, 86400.0, 5), swirl)
    wind = _uniform(6.0, -3.0)
    x0, y0 = _cloud(500, seed=7)
    coef = np.zeros((500, 5))
    coef[:, 0] = 0.03
    kw = {"diffusivity_m2s": 5.0, "jibe_per_hour": 0.04}
    a = Particles(x0, y0, coef=coef, key=np.arange(500, dtype=np.uint32) * 7 + 1)
    b = a.copy()
    Drifter(flow, "rk4", 900.0, wind=wind, **kw).advance(a, 0.0, T_S)
    ens = EnsembleDrifter([Member(flow, wind, 1.0)], "rk4", 900.0, **kw)
    ens.advance(b, ens.member_of(500), 0.0, T_S)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.sign, b.sign) and a.steps == b.steps
    assert np.any(a.sign < 0)  # the jibes drew: the random streams were exercised


def test_share_drifts_as_it_would_alone():
    """A particle's path depends only on its key: its share in an ensemble drifts it as a drift alone does."""
    f1, f2 = _uniform(0.2, 0.1), _uniform(-0.1, 0.3)
    x0, y0 = _cloud(300, seed=11)
    p = Particles(x0, y0)
    ens = EnsembleDrifter([Member(f1, weight=2.0), Member(f2, weight=1.0)], "rk4", 1800.0, diffusivity_m2s=10.0)
    member = ens.member_of(300)
    alone = Particles(x0[member == 1], y0[member == 1], key=np.flatnonzero(member == 1).astype(np.uint32))
    ens.advance(p, member, 0.0, T_S)
    Drifter(f2, "rk4", 1800.0, diffusivity_m2s=10.0).advance(alone, 0.0, T_S)
    assert np.array_equal(p.x[member == 1], alone.x) and np.array_equal(p.y[member == 1], alone.y)


def test_perturbed_copy_scales_and_offsets_sea_nodes_only():
    g = _grid()
    land = np.zeros((g.ny, g.nx), np.uint8)
    land[:, :4] = 1
    base = FlowField.from_arrays(g, [0.0], np.full((1, g.ny, g.nx), 0.2), np.full((1, g.ny, g.nx), -0.1), land=land)
    assert base.perturbed() is base
    u, v = base.perturbed(scale=1.5, offset_ms=(0.05, 0.02)).snapshot(0)
    assert np.allclose(u[:, 4:], 0.35) and np.allclose(v[:, 4:], -0.13)
    assert np.all(u[:, :4] == 0.0) and np.all(v[:, :4] == 0.0)
    # a uniform offset moves a cloud by offset * t on top of the base flow
    x0, y0 = _cloud(50)
    a, b = Particles(x0 + 50e3, y0), Particles(x0 + 50e3, y0)
    Drifter(base, "rk4", 600.0).advance(a, 0.0, 3600.0)
    Drifter(base.perturbed(offset_ms=(0.1, 0.0)), "rk4", 600.0).advance(b, 0.0, 3600.0)
    assert np.allclose(b.x - a.x, 360.0, atol=1e-6) and np.allclose(b.y, a.y, atol=1e-6)


DEMO_FORCING = """extends = "demo"
name = "demo-forcing"

[[forcing]]
source = "synthetic"
weight = 2

[[forcing]]
source = "synthetic"
weight = 1
scale = 1.2
offset_ms = [0.05, 0.0]
"""


def _scenario(tmp_path, text=DEMO_FORCING, name="case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_forcing_tables_load_and_round_trip(tmp_path):
    from tisearch.config.scenario import load_scenario, to_toml

    s = load_scenario(str(_scenario(tmp_path)))
    assert [(m.weight, m.scale, m.offset_ms) for m in s.forcing] == [(2.0, 1.0, (0.0, 0.0)), (1.0, 1.2, (0.05, 0.0))]
    assert load_scenario(str(_scenario(tmp_path, to_toml(s), "back.toml"))) == s
    assert not load_scenario("demo").forcing


@pytest.mark.parametrize("change, key", [
    (("weight = 1\n", "weight = 0\n"), "forcing[1].weight"),
    (("weight = 2\n", "weight = -2\n"), "forcing[0].weight"),
    (("weight = 1\n", "weight = 1\nwind = \"no-such-wind.nc\"\n"), "forcing[1].wind"),
    (("weight = 2\n", "weight = 2\nsigma = 1\n"), "forcing[0].sigma"),
    (("offset_ms = [0.05, 0.0]", "offset_ms = [0.05]"), "forcing[1].offset_ms"),
    (('source = "synthetic"\nweight = 2', 'source = "no/such/hycom_*.nc"\nweight = 2'), "forcing[0].source"),
])
def test_bad_forcing_is_one_line_naming_the_key_exit_2(change, key, tmp_path, capsys):
    from conftest import check

    text = DEMO_FORCING.replace(*change, 1)
    assert text != DEMO_FORCING
    check(capsys, tmp_path, ["show", _scenario(tmp_path, text)], "case.toml", key)


def test_forcing_members_are_the_scenarios_currents_perturbed(tmp_path):
    from tisearch.config.assemble import forcing_members, prepare_drift
    from tisearch.config.scenario import load_scenario

    s = load_scenario(str(_scenario(tmp_path)))
    t_end = s.windows()[0][1]
    plane, flow, _, _, t_splash = prepare_drift(load_scenario("demo"), t_end)
    members = forcing_members(s, plane, flow, t_splash, t_end)
    assert [m.weight for m in members] == [2.0, 1.0] and all(m.wind is None for m in members)
    assert np.array_equal(members[0].flow.times_s, flow.times_s)
    sea = flow.node_land == 0
    for k in (0, flow.times_s.size - 1):
        u, v = flow.snapshot(k)
        u0, v0 = members[0].flow.snapshot(k)
        u1, v1 = members[1].flow.snapshot(k)
        assert np.array_equal(u0, u) and np.array_equal(v0, v)
        assert np.allclose(u1[sea], 1.2 * u[sea] + 0.05, rtol=0, atol=1e-12)
        assert np.allclose(v1[sea], 1.2 * v[sea], rtol=0, atol=1e-12)


def test_one_flow_drift_refuses_forcing(tmp_path):
    """prepare_drift for one flow refuses [[forcing]]: it would leave the other members out unseen."""
    from tisearch.config.assemble import prepare_drift
    from tisearch.config.scenario import load_scenario

    path = _scenario(tmp_path)
    with pytest.raises(InputError) as e:
        prepare_drift(load_scenario(str(path)), "2014-03-10T00:00")
    assert e.value.field == "forcing"
