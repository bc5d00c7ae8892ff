"""`mixing` on a forcing ensemble: every member's flow mapped, the heaviest's as the main map, and the members'
weighted agreement on where the flow is hyperbolic.

Oracles: the agreement of hand-made classes is the weighted fraction computed by hand; on the demo's two-member
ensemble (the synthetic ocean, weight 2, and a faster offset copy, weight 1) the heaviest member's map is the
plain demo's map bit for bit (a second run of the one-flow command) and the agreement is (2 h0 + h1) / 3 of
the members' own classes.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from tisearch.jobs.mixing import with_members
from tisearch.ocean import mixing

H, E, R, U = mixing.HYPERBOLIC, mixing.ELLIPTIC, mixing.HYPERBOLIC_REFLECT, mixing.UNDEFINED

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


def _map(cls) -> xr.Dataset:
    cls = np.asarray(cls, np.int8)
    ny, nx = cls.shape
    return xr.Dataset({"mixing_class": (("y", "x"), cls, {"flag_values": mixing.FLAG_VALUES})},
                      coords={"y": np.arange(ny, dtype=float), "x": np.arange(nx, dtype=float)})


def test_agreement_is_the_weighted_fraction_of_defined_members():
    a = [[H, E, U, R]]
    b = [[H, H, U, E]]
    c = [[E, H, H, U]]
    ds = with_members([_map(a), _map(b), _map(c)], [3.0, 1.0, 1.0], heavy=0)
    agree = ds.hyperbolic_agreement.values[0]
    # column by column: H,H,E -> 4/5; E,H,H -> 2/5; only c defined (H) -> 1; R,E defined of weights 3,1 -> 3/4
    assert np.allclose(agree, [4 / 5, 2 / 5, 1.0, 3 / 4], rtol=0, atol=1e-15)
    assert np.array_equal(ds.mixing_class.values, np.asarray(a, np.int8))
    assert np.array_equal(ds.member_mixing_class.values[2], np.asarray(c, np.int8))
    assert ds.member_weight.values.tolist() == [3.0, 1.0, 1.0] and ds.attrs["heaviest_member"] == 0
    none = with_members([_map([[U]]), _map([[U]])], [1.0, 1.0], heavy=1).hyperbolic_agreement.values
    assert np.isnan(none).all()


@pytest.mark.usefixtures("cpu_env")
def test_mixing_maps_every_member_of_the_demo_ensemble(tmp_path):
    from tisearch.cli import main

    path = tmp_path / "case.toml"
    path.write_text(DEMO_FORCING)
    argv = ["--from", "2014-03-08T12:00", "--days", "2", "--points", "48"]
    assert main(["mixing", str(path), *argv, "--out", str(tmp_path / "ens")]) == 0
    assert main(["mixing", "demo", *argv, "--out", str(tmp_path / "one")]) == 0
    with xr.open_dataset(tmp_path / "ens" / "mixing.nc") as ens, xr.open_dataset(tmp_path / "one" / "mixing.nc") as one:
        cls = ens.member_mixing_class.values
        assert ens.attrs["heaviest_member"] == 0 and ens.member_weight.values.tolist() == [2.0, 1.0]
        assert np.array_equal(ens.mixing_class.values, one.mixing_class.values)
        assert np.array_equal(ens.det_m.values, one.det_m.values, equal_nan=True)
        assert np.array_equal(cls[0], one.mixing_class.values)
        assert (cls[0] != cls[1]).any()  # the faster, offset copy mixes elsewhere
        hyper = (cls == H) | (cls == R)
        both = (cls != U).all(axis=0)
        expect = (2.0 * hyper[0] + hyper[1]) / 3.0
        assert np.allclose(ens.hyperbolic_agreement.values[both], expect[both], rtol=0, atol=1e-12)
