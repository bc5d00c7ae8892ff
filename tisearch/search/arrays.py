"""Where the search grids live: numpy on the host, or Taichi ndarrays on the device.

Chosen once per simulation (the GPU layout keeps every grid on the device so that no grid
crosses between host and device in a search step); the strategies and the coverage allocate
through it and never ask which one it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ArrayLayout:
    """Allocation and transfer of grids: ``device`` True keeps them in Taichi ndarrays.

    dtype: the backend's float type (numpy), for grids and per-agent arrays.
    """

    device: bool
    dtype: type

    def zeros(self, shape, dtype=None) -> np.ndarray:
        """A zeroed host array (agents, weights, counters: they stay on the host)."""
        return np.zeros(shape, dtype=dtype or self.dtype)

    def grid(self, shape, dtype=None):
        """A zeroed grid: a Taichi device array in the device layout, else numpy."""
        if not self.device:
            return self.zeros(shape, dtype)
        import taichi as ti  # only the device layout needs Taichi's array type here

        a = ti.ndarray(ti.f32 if (dtype or self.dtype) == np.float32 else ti.f64, shape)
        a.fill(0)
        return a

    def to_kernel(self, a: np.ndarray):
        """A host grid handed to kernels: uploaded once when grids live on the device."""
        if not self.device:
            return np.ascontiguousarray(a)
        import taichi as ti

        dt = {np.dtype(np.float32): ti.f32, np.dtype(np.float64): ti.f64, np.dtype(np.uint8): ti.u8}[a.dtype]
        d = ti.ndarray(dt, a.shape)
        d.from_numpy(np.ascontiguousarray(a))
        return d

    @staticmethod
    def host(a) -> np.ndarray:
        """A grid as a numpy array (a copy from the device in the device layout)."""
        return a if isinstance(a, np.ndarray) else a.to_numpy()
