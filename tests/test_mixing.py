"""Mesochronic analysis against analytic flow maps (no Taichi involved)."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from matplotlib.colors import rgb_to_hsv
from matplotlib.image import imread
from shapely.geometry import Polygon

from tisearch.errors import InputError
from tisearch.ocean.mixing import (
    ELLIPTIC,
    FLAG_MEANINGS,
    HYPERBOLIC,
    HYPERBOLIC_REFLECT,
    UNDEFINED,
    classify,
    mesochronic_det,
    mesochronic_jacobian,
    mixing_dataset,
    plot_mixing,
)

DUR = 12 * 86400.0  # the paper's 12-day interval (s)
T1 = np.datetime64("2014-03-08T00:00:00")
T2 = T1 + np.timedelta64(12, "D")


def grid(nx=41, ny=31, uniform=True):
    """Axes in metres, centred on 0; the non-uniform one is smoothly stretched."""
    s = np.linspace(-1.0, 1.0, nx)
    r = np.linspace(-1.0, 1.0, ny)
    if not uniform:
        s = s + 0.2 * np.sin(np.pi * s) / np.pi * 2
        r = r + 0.15 * np.sin(np.pi * r) / np.pi * 2
    return 50e3 * s, 40e3 * r


def linear_map(A, x0, y0):
    X, Y = np.meshgrid(x0, y0)
    return A[0, 0] * X + A[0, 1] * Y, A[1, 0] * X + A[1, 1] * Y


def rotation(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


@pytest.mark.parametrize("uniform", [True, False])
def test_pure_strain_is_hyperbolic_with_the_analytic_jacobian(uniform):
    lam = 1.0 / DUR  # lam T = 1
    x0, y0 = grid(uniform=uniform)
    A = np.diag([np.exp(lam * DUR), np.exp(-lam * DUR)])
    M = mesochronic_jacobian(x0, y0, *linear_map(A, x0, y0), DUR)
    expect = np.diag([(np.exp(lam * DUR) - 1) / DUR, (np.exp(-lam * DUR) - 1) / DUR])
    np.testing.assert_allclose(M, np.broadcast_to(expect, M.shape), rtol=1e-9, atol=1e-9 / DUR)
    det = mesochronic_det(M)
    np.testing.assert_allclose(det, np.linalg.det(expect), rtol=1e-9)
    assert np.all(det < 0)
    assert np.all(classify(det, DUR) == HYPERBOLIC)


def test_solid_body_rotation_is_elliptic():
    w = 1.0 / DUR  # w T = 1 rad
    x0, y0 = grid(uniform=False)
    det = mesochronic_det(mesochronic_jacobian(x0, y0, *linear_map(rotation(w * DUR), x0, y0), DUR))
    analytic = (2 - 2 * np.cos(w * DUR)) / DUR**2
    np.testing.assert_allclose(det, analytic, rtol=1e-9)
    assert 0 < analytic < 4 / DUR**2
    assert np.all(classify(det, DUR) == ELLIPTIC)


@pytest.mark.parametrize(
    ("A", "det_t2", "code"),
    [
        (-0.5 * np.eye(2), 2.25, ELLIPTIC),                 # M = -1.5 I / T
        (-2.0 * np.eye(2), 9.0, HYPERBOLIC_REFLECT),        # M = -3 I / T
        (np.diag([-2.0, -0.5]), 4.5, HYPERBOLIC_REFLECT),   # area-preserving, negative eigenvalues
    ],
)
def test_negative_eigenvalues(A, det_t2, code):
    x0, y0 = grid(21, 17)
    det = mesochronic_det(mesochronic_jacobian(x0, y0, *linear_map(A, x0, y0), DUR))
    np.testing.assert_allclose(det * DUR**2, det_t2, rtol=1e-9)
    assert np.all(classify(det, DUR) == code)


def test_classify_thresholds_and_nan():
    T = 100.0
    det = np.array([-1e-9, 0.0, 3.99 / T**2, 4.01 / T**2, np.nan])
    assert classify(det, T).tolist() == [HYPERBOLIC, ELLIPTIC, ELLIPTIC, HYPERBOLIC_REFLECT, UNDEFINED]
    assert classify(det, T).dtype == np.int8
    # backward-time maps: the thresholds depend on (t2 - t1)^2 only
    assert classify(det, -T).tolist() == classify(det, T).tolist()


@pytest.mark.parametrize("uniform", [True, False])
def test_second_order_convergence_on_an_area_preserving_nonlinear_map(uniform):
    """Two composed shears: x' = x + a sin(k y), y' = y + b sin(k x'); det grad T = 1."""
    a, b, k = 8e3, 6e3, 2 * np.pi / 60e3

    def max_error(n):
        x0, y0 = grid(n, n, uniform=uniform)
        X, Y = np.meshgrid(x0, y0)
        xT = X + a * np.sin(k * Y)
        yT = Y + b * np.sin(k * xT)
        det = mesochronic_det(mesochronic_jacobian(x0, y0, xT, yT, DUR))
        exact = -a * b * k**2 * np.cos(k * Y) * np.cos(k * xT) / DUR**2
        return np.max(np.abs(det - exact)) * DUR**2

    e1, e2, e3 = max_error(81), max_error(161), max_error(321)
    orders = np.log2([e1 / e2, e2 / e3])
    assert np.all(orders > 1.85), orders
    assert e3 < 1e-2


def test_nan_spoils_exactly_the_finite_difference_stencil():
    x0, y0 = grid(11, 9)
    xT, yT = linear_map(rotation(1.0), x0, y0)
    xT[4, 5] = np.nan          # interior point
    yT[0, 2] = np.inf          # edge point: row 0 and column 0 use one-sided three-point stencils
    cls = classify(mesochronic_det(mesochronic_jacobian(x0, y0, xT, yT, DUR)), DUR)
    undefined = {tuple(ij) for ij in np.argwhere(cls == UNDEFINED)}
    expect = {(4, 5), (3, 5), (5, 5), (4, 4), (4, 6),
              (0, 2), (1, 2), (0, 1), (0, 3), (0, 0)}
    assert undefined == expect
    assert np.all(cls[cls != UNDEFINED] == ELLIPTIC)


def test_bad_input_raises_input_error():
    x0, y0 = grid(11, 9)
    xT, yT = linear_map(np.eye(2), x0, y0)
    with pytest.raises(InputError, match="xT"):
        mesochronic_jacobian(x0, y0, xT[:, :-1], yT, DUR)
    with pytest.raises(InputError, match="ascending"):
        mesochronic_jacobian(x0[::-1], y0, xT, yT, DUR)
    with pytest.raises(InputError, match="duration_s"):
        mesochronic_jacobian(x0, y0, xT, yT, 0.0)
    with pytest.raises(InputError, match="t2"):
        mixing_dataset(x0, y0, xT, yT, T1, T1)


def test_mixing_dataset_round_trips_through_netcdf(tmp_path):
    x0, y0 = grid(21, 17)
    xT, yT = linear_map(rotation(1.0), x0, y0)
    xT[3, 3] = np.nan
    X, Y = np.meshgrid(x0, y0)
    lon, lat = 95.0 + X / 1e5, -35.0 + Y / 1.1e5
    ds = mixing_dataset(x0, y0, xT, yT, T1, T2, lon=lon, lat=lat, attrs={"area": "P"})
    path = tmp_path / "mixing.nc"
    ds.to_netcdf(path)
    with xr.open_dataset(path) as back:
        back = back.load()
    assert back.attrs["t1"] == "2014-03-08T00:00:00"
    assert back.attrs["t2"] == "2014-03-20T00:00:00"
    assert np.datetime64(back.attrs["t2"]) - np.datetime64(back.attrs["t1"]) == np.timedelta64(12, "D")
    assert back.attrs["duration_s"] == DUR
    assert back.attrs["area"] == "P"
    assert back.attrs["Conventions"].startswith("CF-")
    assert back["det_m"].attrs["units"] == "s-2"
    assert back["final_x"].attrs["units"] == "m" and back["x"].attrs["units"] == "m"
    assert back["lon"].attrs["standard_name"] == "longitude"
    np.testing.assert_array_equal(back["lat"].values, lat)
    c = back["mixing_class"]
    assert c.dtype == np.int8
    meanings = dict(zip(c.attrs["flag_meanings"].split(), c.attrs["flag_values"].tolist(), strict=True))
    assert c.attrs["flag_meanings"] == FLAG_MEANINGS
    assert meanings["mesohyperbolic"] == HYPERBOLIC and meanings["mesoelliptic"] == ELLIPTIC
    assert meanings["undefined"] == UNDEFINED
    assert meanings["mesohyperbolic_with_reflection"] == HYPERBOLIC_REFLECT
    np.testing.assert_array_equal(c.values, ds["mixing_class"].values)
    np.testing.assert_array_equal(back["det_m"].values, ds["det_m"].values)  # NaNs included
    np.testing.assert_array_equal(back["final_y"].values, yT)
    assert int(c.values[3, 3]) == UNDEFINED
    np.testing.assert_allclose(np.nanmax(back["det_m"].values), (2 - 2 * np.cos(1.0)) / DUR**2, rtol=1e-9)


def hue_fractions(path):
    rgb = imread(path)[..., :3]
    hsv = rgb_to_hsv(rgb)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    coloured = (s > 0.25) & (v > 0.15)
    red = coloured & ((h < 0.05) | (h > 0.95))
    blue = coloured & (h > 0.5) & (h < 0.72)
    return red.sum() / rgb[..., 0].size, blue.sum() / rgb[..., 0].size, red, v


@pytest.mark.parametrize(
    ("A", "colour"),
    [
        (np.diag([np.e, 1 / np.e]), "red"),
        (rotation(1.0), "blue"),
        (-2.0 * np.eye(2), "dark red"),
    ],
)
def test_plot_colours_follow_the_class(tmp_path, A, colour):
    x0, y0 = grid(41, 31, uniform=False)
    ds = mixing_dataset(x0, y0, *linear_map(A, x0, y0), T1, T2)
    X, Y = np.meshgrid(x0, y0)
    rng = np.random.default_rng(1)
    tracers = rng.uniform([-40e3, -30e3], [40e3, 30e3], size=(500, 2))
    box = Polygon([(-20e3, -15e3), (20e3, -15e3), (20e3, 15e3), (-20e3, 15e3)])
    path = tmp_path / "mix.png"
    plot_mixing(ds, path, tracers_xy=tracers, polygons=[box], title="test",
                lonlat=(95.0 + X / 1e5, -35.0 + Y / 1.1e5))
    red_frac, blue_frac, red, v = hue_fractions(path)
    # the map fills a large part of the figure; the colour bar carries a little of each colour
    if colour == "blue":
        assert blue_frac > 0.3 and red_frac < 0.1 * blue_frac
    else:
        assert red_frac > 0.3 and blue_frac < 0.1 * red_frac
        bright = np.median(v[red])
        assert (bright < 0.6) if colour == "dark red" else (bright > 0.8)


def test_plot_undefined_is_white(tmp_path):
    x0, y0 = grid(41, 31)
    xT, yT = linear_map(np.diag([np.e, 1 / np.e]), x0, y0)
    xT[:] = np.nan
    path = tmp_path / "empty.png"
    plot_mixing(mixing_dataset(x0, y0, xT, yT, T1, T2), path)
    red_frac, blue_frac, _, _ = hue_fractions(path)
    assert red_frac < 0.05 and blue_frac < 0.05   # only the colour bar is coloured
