"""The ocean: NetCDF readers (currents), the embedded synthetic ocean, the search plane and the
velocities served on it, and the Lagrangian mixing diagnostics."""
