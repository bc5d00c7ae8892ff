"""Every strategy tisearch knows: its name, its label for people, its colour, where it lives.

This is the one table that scenario validation, the figures, the video and the report read.
Adding a strategy is a module in this package and one line here. The implementing class is
named by module and attribute and imported only when a simulation needs it, so reading the
table costs nothing.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass


@dataclass(frozen=True)
class StrategyInfo:
    """One registered strategy.

    name: the key used in scenarios, on the command line and in results files.
    label: how figures, videos and reports name it.
    colour: ``#rrggbb`` (matplotlib); :meth:`bgr` gives OpenCV's order.
    impl: ``"module:attribute"`` of the class, imported on demand.
    family: ``"steered"`` (agents steered by a potential) or ``"planned"`` (tracks planned at a
    window's start).
    default: whether a scenario that names no strategies runs it (:func:`defaults`).
    """

    name: str
    label: str
    colour: str
    impl: str
    family: str
    default: bool = True

    def bgr(self) -> tuple[int, int, int]:
        """The colour as OpenCV's (blue, green, red), 0-255."""
        h = self.colour.lstrip("#")
        r, g, b = (int(h[i:i + 2], 16) for i in (0, 2, 4))
        return (b, g, r)

    def load(self):
        """The implementing class."""
        module, attr = self.impl.split(":")
        return getattr(importlib.import_module(module), attr)


_S = "tisearch.search.strategies"
REGISTRY: dict[str, StrategyInfo] = {s.name: s for s in (
    StrategyInfo("mdsmc", "mDSMC", "#eb4646", f"{_S}.steered:MDSMC", "steered"),
    StrategyInfo("dsmc", "DSMC", "#ff9628", f"{_S}.steered:DSMC", "steered"),
    StrategyInfo("lawnmower-reported", "lawnmower (reported areas)", "#3c96eb", f"{_S}.lawnmowers:Reported", "planned"),
    StrategyInfo("lawnmower-hull", "lawnmower (convex hull)", "#c864d2", f"{_S}.lawnmowers:Hull", "planned"),
    StrategyInfo("lawnmower-matched", "lawnmower (matched)", "#3cbe96", f"{_S}.lawnmowers:Matched", "planned"),
    StrategyInfo("planner", "planner (drifting frame)", "#1f1f8c", f"{_S}.planner:Planner", "planned"),
    # IAMSAR patterns and hand method, run only when named (options: NAME:key=value; strategies/patterns.py)
    StrategyInfo("pattern-ps", "parallel track (PS)", "#2ca02c", f"{_S}.patterns:Pattern", "planned", False),
    StrategyInfo("pattern-cs", "creeping line (CS)", "#9467bd", f"{_S}.patterns:Pattern", "planned", False),
    StrategyInfo("pattern-ss", "expanding square (SS)", "#d62728", f"{_S}.patterns:Pattern", "planned", False),
    StrategyInfo("pattern-vs", "sector (VS)", "#e377c2", f"{_S}.patterns:Pattern", "planned", False),
    StrategyInfo("pattern-ts", "track line (TS)", "#bcbd22", f"{_S}.patterns:Pattern", "planned", False),
    StrategyInfo("iamsar-hand", "IAMSAR hand method", "#17becf", f"{_S}.patterns:Hand", "planned", False),
    StrategyInfo("patterns-mixed", "patterns by sub-area", "#8c564b", f"{_S}.patterns:Mixed", "planned", False),
)}

# strategies whose names take ``:key=value`` options, and the module whose ``entry(name)`` parses them
_OPTIONED = {b: f"{_S}.patterns" for b in ("pattern-ps", "pattern-cs", "pattern-ss", "pattern-vs", "pattern-ts",
                                           "iamsar-hand", "patterns-mixed")}

# colours for strategies a results file names but this table does not (a toy strategy in a test,
# a file from a newer version)
SPARE_COLOURS = ("#7f7f7f", "#8c564b", "#17becf", "#bcbd22")


def names() -> tuple[str, ...]:
    """Registered strategy names, in the table's order."""
    return tuple(REGISTRY)


def defaults() -> tuple[str, ...]:
    """The strategies a scenario that names none runs: the registered ones marked ``default``."""
    return tuple(n for n, s in REGISTRY.items() if s.default)


def resolve(name: str) -> StrategyInfo:
    """The entry of ``name``, registering it first when it is a strategy with options (``pattern-ss:legs=8``).

    Raises InputError (from the strategy's parser) for bad options.
    """
    if name not in REGISTRY and name.split(":", 1)[0] in _OPTIONED:
        register(importlib.import_module(_OPTIONED[name.split(":", 1)[0]]).entry(name))
    return info(name)


def info(name: str) -> StrategyInfo:
    """The entry of ``name``; an unregistered name (an old results file) gets a spare colour."""
    if name in REGISTRY:
        return REGISTRY[name]
    if name.startswith("tracks:"):  # given tracks to judge (a worker process that was not told): strategies/tracks.py
        return StrategyInfo(name, name, "#111111", f"{_S}.tracks:Tracks", "planned")
    base = name.split(":", 1)[0]
    if base in _OPTIONED and base in REGISTRY:  # a pattern with options (a worker process that was not told)
        return StrategyInfo(name, name, REGISTRY[base].colour, REGISTRY[base].impl, "planned", False)
    spare = SPARE_COLOURS[sum(map(ord, name)) % len(SPARE_COLOURS)]
    return StrategyInfo(name, name, spare, "", "unknown")


def register(entry: StrategyInfo) -> None:
    """Add ``entry`` to the table (a strategy outside this package: a plug-in, a test's toy).

    Raises ValueError if the name is taken.
    """
    if entry.name in REGISTRY:
        raise ValueError(f"strategy {entry.name!r} is already registered")
    REGISTRY[entry.name] = entry


def unregister(name: str) -> None:
    """Remove the entry ``name`` (no error if absent)."""
    REGISTRY.pop(name, None)


@contextmanager
def registered(entry: StrategyInfo) -> Iterator[StrategyInfo]:
    """``entry`` registered inside the ``with`` block only (tests)."""
    register(entry)
    try:
        yield entry
    finally:
        unregister(entry.name)
