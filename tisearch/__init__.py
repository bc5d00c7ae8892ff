"""tisearch: plan and judge searches for objects adrift at sea.

Drift (Lagrangian tracers through NetCDF currents), search (mDSMC, DSMC and
lawnmower agents) and judging (Monte-Carlo detection) on Taichi kernels.
"""

import os as _os

__version__ = "0.1.0"

# Taichi posts a version check to the internet unless told not to; set it before
# anything imports taichi.
_os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
