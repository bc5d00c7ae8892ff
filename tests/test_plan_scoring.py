"""The fleet's expected POS from exposures counted once (`fleet_exposures`, `fleet_pos`) against `expected_pos`."""

import numpy as np

from tisearch.search import planner as pl
from tisearch.search.sensors import paper_sensor

V = 80.0


def _planes(rng, k):
    planes = []
    for _ in range(k):
        q = np.cumsum(rng.normal(0.0, 2000.0, (40, 2)), axis=0)
        planes.append(pl.AircraftPlan(label_xy=q, xy=q, t_s=np.zeros(len(q)), speed_ms=V, duration_s=3600.0))
    return planes


def _grounded(a):
    e = np.empty((0, 2))
    return pl.AircraftPlan(label_xy=e, xy=e, t_s=np.empty(0), speed_ms=a.speed_ms, duration_s=0.0)


def test_grounding_an_exposure_is_judging_without_it():
    """Leaving a plane's exposure out gives, bit for bit, what judging the fleet with its path emptied gives."""
    rng = np.random.default_rng(3)
    samples = (rng.normal(0.0, 8000.0, (4000, 2)), np.full(4000, 1.0 / 4000))
    planes = _planes(rng, 4)
    sensors = [paper_sensor(1500.0, 2.0, V)] * 4
    args = (None, None, None)
    weight, expo = pl.fleet_exposures(*args, planes, 1500.0, 2.0, samples, sensors)
    assert (pl.fleet_pos(weight, expo)) == pl.expected_pos(*args, planes, 1500.0, 2.0, samples, sensors)
    expo[1] = None
    planes[1] = _grounded(planes[1])
    total, per = pl.fleet_pos(weight, expo)
    want_total, want_per = pl.expected_pos(*args, planes, 1500.0, 2.0, samples, sensors)
    assert total == want_total and per == want_per
    assert per[1] == 0.0 and total < 1.0


def test_fleet_pos_is_eq6_of_summed_exposure():
    """Eq. 6: sum w (1 - exp(-sum_i c_i)); each share is the plane's own sum w (1 - exp(-c_i))."""
    w = np.array([0.25, 0.5, 0.25])
    expo = [np.array([0.0, 1.0, 2.0]), None, np.array([1.0, 0.0, np.log(2.0)])]
    total, per = pl.fleet_pos(w, expo)
    c = np.array([1.0, 1.0, 2.0 + np.log(2.0)])
    assert np.isclose(total, float(np.sum(w * (1.0 - np.exp(-c)))))
    assert per[1] == 0.0
    assert np.isclose(per[2], 0.25 * (1 - np.exp(-1.0)) + 0.25 * 0.5)
