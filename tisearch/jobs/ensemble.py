"""An ensemble's batches of realizations: run here, or on a Dask cluster, each kept as it finishes.

A realization's numbers depend only on the seed and its number, not on the batch or the
process it runs in (tests/test_engine.py), so the batches can run in any order, in other
processes or on other machines, and the merged results are the same, bit for bit on the CPU,
as one process's. Only the first batch stores the drifting targets' frames (``tracked``), so
which batch carries them is fixed by the plan, never by which worker finishes first.

On a cluster each worker builds the scenario's setup once (the currents are read on the
worker: the files must be at the same path there, or the scenario uses the embedded ocean)
and starts its own Taichi backend (a worker is a spawned process: Taichi is never forked
after ``ti.init``).
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

#: the setups a worker process has built, by (settings hash, delay): a worker keeps one
_WORKER_SIMS: dict = {}


def plan_batches(n_real: int, batch: int) -> list[np.ndarray]:
    """Realization numbers of each batch, in order (``batch`` 0 or >= n_real: one batch)."""
    size = batch or n_real
    return [np.arange(i, min(i + size, n_real)) for i in range(0, n_real, size)]


def worker_batch(scenario, delay_days: int, strategies, backend_name: str, precision: str, digest: str,
                 realizations, tracked: int) -> dict:
    """Run one batch in a worker process: the setup is built once per process and settings.

    Parameters
    ----------
    scenario : tisearch.config.scenario.Scenario
        The resolved scenario (pickled to the worker).
    delay_days : int
        Whole days the search is shifted by.
    strategies : tuple of str or None
        As given to :func:`tisearch.config.assemble.build_setup`.
    backend_name, precision : str
        The client's backend choice (``cpu``/``gpu``/``auto``, ``f32``/``f64``).
    digest : str
        The run's settings hash (keys the cached setup).
    realizations : array of int
        The batch's realization numbers.
    tracked : int
        How many of its first realizations store target frames.
    """
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    from tisearch import backend
    from tisearch.config.assemble import build_setup
    from tisearch.jobs.guard import GuardedSimulation

    backend.init(backend_name, precision)
    key = (digest, int(delay_days))
    if key not in _WORKER_SIMS:
        _WORKER_SIMS.clear()
        setup, meta = build_setup(scenario, delay_days=delay_days, strategies=strategies,
                                  progress=lambda *a, **k: None)
        _WORKER_SIMS[key] = GuardedSimulation(setup, t_ref=meta["t_splash"])
    return _WORKER_SIMS[key].run(np.asarray(realizations), tracked=tracked)


def connect(scheduler: str | None = None, workers: int | None = None, timeout: str = "20s"):
    """A dask.distributed Client: to ``scheduler`` (``tcp://HOST:PORT``), or a local cluster of ``workers``.

    The local cluster's workers are spawned processes with one thread each (Taichi runs one
    kernel launch at a time per process and uses the cores itself).
    """
    from tisearch.errors import InputError

    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a dependency of the package
        raise InputError("--scheduler/--workers", "dask", "dask[distributed] installed") from None
    if scheduler:
        try:
            return Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError("--scheduler", "scheduler", "a reachable dask scheduler address such as "
                             "tcp://HOST:8786", got=f"{scheduler} ({type(e).__name__}: {e})") from None
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}):
        cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
    return Client(cluster)


def close(client) -> None:
    """Close a client and, when it started it, its local cluster."""
    cluster = getattr(client, "cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()


def run_batches(sim_factory: Callable, batches: list, *, delay_days: int, checkpoint=None, client=None,
                job: dict | None = None, on_batch: Callable | None = None, progress: Callable | None = None,
                log: Callable = print) -> list[dict]:
    """Every batch's engine output, in plan order: loaded from the checkpoint, or computed and kept.

    Parameters
    ----------
    sim_factory : callable
        ``sim_factory() -> Simulation`` for running here (called once, only if a batch is left).
    batches : list of array of int
        The plan (:func:`plan_batches`).
    delay_days : int
        The delay these batches belong to (names the checkpoint files).
    checkpoint : tisearch.jobs.checkpoint.Checkpoint, optional
        Where finished batches are stored as they finish, and read back on a resume.
    client : dask.distributed.Client, optional
        Run the batches left on this cluster (``job`` gives :func:`worker_batch` its arguments).
    on_batch : callable, optional
        ``on_batch(batch_index)`` after each batch is done (and stored).
    progress : callable, optional
        ``progress(n, window)`` per search step, for batches run here.
    """
    runs: dict[int, dict] = {}
    if checkpoint is not None:
        for bi in range(len(batches)):
            out = checkpoint.load(delay_days, bi)
            if out is not None:
                runs[bi] = out
        if runs:
            log(f"resuming: {len(runs)} of {len(batches)} batches already done (delay {delay_days} d)")
    todo = [bi for bi in range(len(batches)) if bi not in runs]

    def keep(bi, out):
        if checkpoint is not None:
            checkpoint.save(delay_days, bi, out)
        runs[bi] = out
        if on_batch is not None:
            on_batch(bi)

    if todo and client is None:
        sim = sim_factory()
        for bi in todo:
            keep(bi, sim.run(batches[bi], progress=progress, tracked=1 if bi == 0 else 0))
    elif todo:
        from dask.distributed import as_completed

        futures = {}
        for bi in todo:
            f = client.submit(worker_batch, job["scenario"], delay_days, job["strategies"], job["backend"],
                              job["precision"], job["digest"], batches[bi], 1 if bi == 0 else 0,
                              key=f"tisearch-{job['digest'][:12]}-d{delay_days}-b{bi}", pure=False)
            futures[f] = bi
        try:
            for f in as_completed(list(futures)):
                keep(futures[f], f.result())
        finally:
            for f in futures:
                f.cancel()
    ordered = [runs[bi] for bi in range(len(batches))]
    for out in ordered[1:]:  # only the first batch stores target frames
        out["target_x"] = ordered[0]["target_x"]
        out["target_y"] = ordered[0]["target_y"]
    return ordered
