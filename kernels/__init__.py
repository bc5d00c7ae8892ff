"""Taichi kernels of tisearch (Taichi code only: no I/O, no datetimes, no app imports).

Each module holds point functions (``@ti.func``) and kernels (``@ti.kernel``); host
code in ``tisearch`` picks time slices, swaps buffers and launches them.
"""
