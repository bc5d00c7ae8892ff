"""10 m winds from NetCDF: ERA5 and any CF file, read by the currents' reader.

The wind is an east/north vector field on a lon/lat grid exactly like the currents, so
:func:`open_wind` is :func:`tisearch.ocean.currents.open_currents` with the wind's names:
ERA5's ``u10``/``v10`` (either the CDS's ``time`` or its newer ``valid_time``), or CF
``eastward_wind``/``northward_wind``, or ``x_wind``/``y_wind`` (on a regular lon/lat grid the
grid's x and y axes point east and north, so they are the same components; rotated or
projected grids are refused by the reader). Everything else is shared: lazy reading of
the box and the bracketing times, files / globs / lists joined in time, both longitude
conventions, either latitude order, scale_factor and fill values, m/s or cm/s.

The drift samples the wind on its own grid and time axis (``kernels/drift.py``).
"""

from __future__ import annotations

from tisearch.ocean.currents import Currents, VectorSpec, open_currents

__all__ = ["WIND", "open_wind"]

WIND = VectorSpec(
    layouts=(("era5", "u10", "v10"),),
    std_pairs=(("eastward_wind", "northward_wind"), ("x_wind", "y_wind")),
    accepted="ERA5 u10/v10, or variables with CF standard_name eastward_wind/northward_wind "
             "(or x_wind/y_wind on a lon/lat grid)",
)


def open_wind(source, box=None, time_range=None, time_shift=None) -> Currents:
    """Open 10 m winds lazily (coordinates only are read here).

    Parameters
    ----------
    source : str, pathlib.Path, list or tuple of those, or xarray.Dataset
        A NetCDF file, a glob pattern, several of them (joined along time), or a Dataset.
    box : tuple of float or callable, optional
        (lon_min, lon_max, lat_min, lat_max) degrees, in either convention, or a callable
        given the file's extent; only the box plus one cell is read.
    time_range : tuple of numpy.datetime64, optional
        (t0, t1): the files must cover it (else :class:`InputError` naming the file and ``time``).
    time_shift : numpy.timedelta64, optional
        Added to the file's times.

    Returns
    -------
    Currents
        ``snapshot(i)`` gives eastward and northward 10 m wind (m/s), NaN where missing.
    """
    return open_currents(source, box=box, time_range=time_range, time_shift=time_shift, spec=WIND)
