"""Checkpoint and resume of a run: each finished batch is kept durably in ``OUT/.partial/``.

Layout of an output folder while a run is going::

    OUT/.partial/manifest.json        the settings hash and the batch plan (written atomically)
    OUT/.partial/d00-b0003.pkl        batch 3 of delay 0: the engine's output dict, exactly
    OUT/.tisearch-run.json            written last, when results, figures and report are all there

A batch file is written to a temporary name, flushed to disk (fsync) and renamed, so a batch
file that exists is whole: a run killed with SIGKILL loses at most the batches in flight. Run
again with the same command, it finds the manifest of the same settings, keeps the finished
batches and computes the rest; the results are the same as an uninterrupted run's because a
realization's numbers do not depend on the batch or process it ran in (tests/test_engine.py).

An output folder that holds a finished run, or an unfinished one of other settings, is not
touched unless ``overwrite`` is given (:func:`prepare`).

Batch files are Python pickles (they hold nested dicts of arrays and polygons): load only
output folders you made yourself.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import tempfile
from pathlib import Path

import numpy as np

from tisearch.errors import InputError
from tisearch.outputs.atomic import publish

PARTIAL = ".partial"
MANIFEST = "manifest.json"
FINISHED = ".tisearch-run.json"
FORMAT = 1  # bump when the batch files change meaning


def settings_hash(scenario_toml: str, **extra) -> str:
    """SHA-256 of the resolved settings (comment lines dropped) and of ``extra`` (backend, strategies...).

    Two runs with the same hash give the same numbers; the scenario file's own path is not part
    of it (``to_toml`` writes it in a comment).
    """
    body = "\n".join(ln for ln in scenario_toml.splitlines() if not ln.lstrip().startswith("#"))
    blob = json.dumps({"format": FORMAT, "toml": body, **{k: extra[k] for k in sorted(extra)}},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def _durable_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all, and on disk before returning."""
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        publish(tmp, path)  # the permissions of a plain open(), then the rename
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    try:  # the rename itself is durable once the folder is synced
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def finished_record(out_dir: Path) -> Path | None:
    """The file that shows ``out_dir`` holds a finished run (the marker, results.nc, report.md), or None."""
    for name in (FINISHED, "results.nc", "report.md"):
        if (out_dir / name).is_file():
            return out_dir / name
    subs = sorted(out_dir.glob("delay-*d/results.nc")) if out_dir.is_dir() else []
    return subs[0] if subs else None


class Checkpoint:
    """The finished batches of one run in ``OUT/.partial``; see the module docstring."""

    def __init__(self, out_dir, digest: str):
        self.out_dir = Path(out_dir)
        self.dir = self.out_dir / PARTIAL
        self.digest = digest

    # ------------------------------------------------------------------ state
    def _manifest(self) -> dict | None:
        p = self.dir / MANIFEST
        if not p.is_file():
            return None
        try:
            return json.loads(p.read_text())
        except (OSError, ValueError):
            return {}

    def start(self) -> int:
        """Create (or keep) the partial folder for these settings; returns the batches already done."""
        self.dir.mkdir(parents=True, exist_ok=True)
        m = self._manifest()
        if m is None or m.get("settings_hash") != self.digest:
            for p in self.dir.iterdir():
                if p.is_file():
                    p.unlink()
            _durable_write(self.dir / MANIFEST, json.dumps({"settings_hash": self.digest,
                                                            "format": FORMAT}).encode())
        return len(list(self.dir.glob("d[0-9][0-9]-*.pkl")))

    @staticmethod
    def _name(delay: int, task) -> str:
        """``d00-b0003.pkl`` (batch 3 of every strategy) or ``d05-mdsmc-r0050.pkl`` (a task's key)."""
        key = f"b{int(task):04d}" if isinstance(task, int | np.integer) else str(task)
        return f"d{int(delay):02d}-{key}.pkl"

    def load(self, delay: int, batch):
        """The stored output of one batch (a number or a task key), or None when it is not done (or unreadable)."""
        p = self.dir / self._name(delay, batch)
        if not p.is_file():
            return None
        try:
            with open(p, "rb") as f:
                return pickle.load(f)
        except Exception:  # a damaged file is a batch to compute again, never a wrong result
            return None

    def save(self, delay: int, batch, out: dict) -> None:
        """Store one finished batch durably."""
        _durable_write(self.dir / self._name(delay, batch), pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL))

    def finish(self, summary: dict) -> None:
        """Mark the run finished (the marker written first), then drop the partial batches."""
        _durable_write(self.out_dir / FINISHED, json.dumps({"settings_hash": self.digest, **summary},
                                                           indent=1, default=str).encode())
        shutil.rmtree(self.dir, ignore_errors=True)


def prepare(out_dir, digest: str, overwrite: bool = False) -> Checkpoint:
    """Decide what an output folder allows, before anything is computed or written.

    Empty or new: a fresh run. Unfinished run of the same settings: resumed. A finished run,
    or an unfinished one of other settings: :class:`InputError` naming ``--overwrite``, and
    nothing touched, unless ``overwrite`` (then the partial batches are dropped; the results
    are replaced, each file atomically, as the new run writes them).
    """
    out_dir = Path(out_dir)
    ck = Checkpoint(out_dir, digest)
    m = ck._manifest()
    if overwrite:
        if ck.dir.exists():
            shutil.rmtree(ck.dir)
        if (out_dir / FINISHED).is_file():
            (out_dir / FINISHED).unlink()
        return ck
    if m is not None:
        if m.get("settings_hash") != digest:
            raise InputError(out_dir, "--out", "a folder with no run of other settings in it, or --overwrite",
                             got=f"an unfinished run of other settings ({ck.dir})")
        return ck
    done = finished_record(out_dir)
    if done is not None:
        raise InputError(out_dir, "--out", "a folder without a finished run, or --overwrite to replace it",
                         got=f"a finished run ({done.name})")
    return ck
