"""Leeway: how the 10 m wind pushes a floating object, by object class (Allen and Plourde 1999).

The classes and coefficients are in ``leeway_classes.csv`` beside this file (its header
cites the source: the US Coast Guard's field experiments as tabulated in OpenDrift's Leeway
model, whose keys each class maps to). For one object

    downwind  L_d = a_d W + b_d,   crosswind  L_c = a_c W + b_c   (cm/s, W the 10 m wind in m/s),

and every particle draws its own coefficients the way OpenDrift's Leeway model does (after
Allen 2005): eps ~ N(0, std) cm/s, slope a + eps / 20, offset b + eps / 2 (so that at W = 10 m/s
the drawn leeway's spread is the table's std), a negative downwind slope redrawn; the
crosswind side (right or left of downwind, with its own coefficients) is chosen with equal
odds, and a jibe (at ``JIBE_PER_HOUR``) reverses the class's crosswind slope (the drawn
perturbation and the offset keep their sign), as OpenDrift's Leeway model jibes.

A simple windage (a fraction of the wind, downwind) is the class-free alternative.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from tisearch.errors import InputError

__all__ = ["LeewayClass", "classes", "leeway_class", "draw_leeway", "windage_coefficients", "JIBE_PER_HOUR"]

TABLE = Path(__file__).with_name("leeway_classes.csv")

# OpenDrift's Leeway default (element property jibe_probability): 4 % per hour
JIBE_PER_HOUR = 0.04


@dataclass(frozen=True)
class LeewayClass:
    """One row of the table: slopes in % of the wind speed, offsets and standard deviations in cm/s."""

    name: str
    opendrift_key: str
    dw_slope_pct: float
    dw_offset_cms: float
    dw_std_cms: float
    cwr_slope_pct: float
    cwr_offset_cms: float
    cwr_std_cms: float
    cwl_slope_pct: float
    cwl_offset_cms: float
    cwl_std_cms: float
    description: str


@lru_cache(maxsize=1)
def classes() -> dict[str, LeewayClass]:
    """The table, by class name."""
    with open(TABLE, newline="") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    out = {}
    for r in rows:
        out[r["name"]] = LeewayClass(r["name"], r["opendrift_key"],
                                     *(float(r[k]) for k in list(r)[2:11]), r["description"])
    return out


def leeway_class(name: str, where="leeway_class") -> LeewayClass:
    """The class called ``name`` (or its OpenDrift key); :class:`InputError` naming ``where`` otherwise."""
    table = classes()
    if name in table:
        return table[name]
    for c in table.values():
        if c.opendrift_key.lower() == str(name).lower():
            return c
    raise InputError(where, "leeway_class", f"one of {', '.join(table)} (or their OpenDrift keys "
                     f"{', '.join(c.opendrift_key for c in table.values())})", got=repr(name))


def draw_leeway(cls: LeewayClass, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Each particle's leeway coefficients, drawn as OpenDrift's Leeway model draws them.

    Returns
    -------
    coef : (n, 5) float64
        Downwind slope (1), downwind offset (m/s), the class's crosswind slope (1, the part a
        jibe reverses), the particle's crosswind slope perturbation (1), crosswind offset (m/s);
        crosswind positive to the right of downwind: the kernels' ``Particles.coef``.
    sign : (n,) int8
        +1: the crosswind side as drawn (a jibe flips it).
    """
    n = int(n)
    eps_d = rng.standard_normal(n) * cls.dw_std_cms
    bad = cls.dw_slope_pct + eps_d / 20.0 < 0.0
    while bad.any():  # a negative downwind slope is unphysical: redraw those
        eps_d[bad] = rng.standard_normal(int(bad.sum())) * cls.dw_std_cms
        bad = cls.dw_slope_pct + eps_d / 20.0 < 0.0
    right = rng.random(n) < 0.5
    z = rng.standard_normal(n)
    eps_c = z * np.where(right, cls.cwr_std_cms, cls.cwl_std_cms)
    coef = np.empty((n, 5))
    coef[:, 0] = (cls.dw_slope_pct + eps_d / 20.0) / 100.0
    coef[:, 1] = (cls.dw_offset_cms + eps_d / 2.0) / 100.0
    coef[:, 2] = np.where(right, cls.cwr_slope_pct, cls.cwl_slope_pct) / 100.0
    coef[:, 3] = eps_c / 20.0 / 100.0
    coef[:, 4] = (np.where(right, cls.cwr_offset_cms, cls.cwl_offset_cms) + eps_c / 2.0) / 100.0
    return coef, np.ones(n, np.int8)


def windage_coefficients(windage: float, n: int, where="windage") -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of a simple windage: ``windage`` (a fraction, 0..0.2) of the wind, downwind."""
    if not 0.0 <= float(windage) <= 0.2:
        raise InputError(where, "windage", "a fraction of the 10 m wind in 0 .. 0.2 (e.g. 0.03)", got=windage)
    coef = np.zeros((int(n), 5))
    coef[:, 0] = float(windage)
    return coef, np.ones(int(n), np.int8)
