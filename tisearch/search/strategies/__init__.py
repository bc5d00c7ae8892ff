"""The search strategies: one module per family, one registry (:mod:`.registry`) that names them.

The registry is light (no Taichi, no physics) so that scenario validation, figures, the video and
the report can read names, labels and colours without importing the engine.
"""
