"""tisearch: plan and judge searches for objects adrift at sea.

Drift (Lagrangian tracers through NetCDF currents), search (mDSMC, DSMC and
lawnmower agents) and judging (Monte-Carlo detection) on Taichi kernels.
"""

import os as _os

__version__ = "0.1.0"

# Taichi posts a version check to the internet unless told not to; set it before
# anything imports taichi.
_os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

# In a source checkout, kernels/ and scenarios/ sit beside tisearch/ (the layout the
# user fixed); an installed package carries them as tisearch.kernels and
# tisearch.scenarios. Let the source tree resolve the same names.
_here = _os.path.dirname(_os.path.abspath(__file__))
_root = _os.path.dirname(_here)
if not _os.path.isdir(_os.path.join(_here, "kernels")) and _os.path.isfile(
    _os.path.join(_root, "kernels", "__init__.py")
):
    __path__.append(_root)  # noqa: F821  (package __path__)
