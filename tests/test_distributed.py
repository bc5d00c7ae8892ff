"""An ensemble on a 2-worker Dask LocalCluster gives the one-process results, bit for bit on the CPU.

The workers are spawned processes (Taichi is started in each, never forked); each builds the
scenario's setup itself from the pickled scenario and runs the batches it is given.
"""

from __future__ import annotations

import pytest
from test_resume import _cpu, assert_identical, load, reference, reference_run, scenario  # noqa: F401 (fixtures)

from tisearch import cli
from tisearch.errors import InputError
from tisearch.jobs import ensemble

pytest.importorskip("dask.distributed")


def test_two_local_workers_match_one_process(scenario, reference, tmp_path, capsys):  # noqa: F811
    out = tmp_path / "out"
    capsys.readouterr()
    assert cli.main(["run", str(scenario), "--out", str(out), "--no-progress", "--workers", "2"]) == 0
    log = capsys.readouterr().out
    assert "on 2 dask workers" in log, log
    assert_identical(load(out / "results.nc"), reference)


def test_scheduler_address_checked(tmp_path, scenario, capsys):  # noqa: F811
    assert cli.main(["run", str(scenario), "--out", str(tmp_path / "o"), "--scheduler", "localhost"]) == 2
    assert "--scheduler" in capsys.readouterr().err
    with pytest.raises(InputError, match="--scheduler"):
        ensemble.connect("tcp://127.0.0.1:9", timeout="2s")  # nothing listens on the discard port
    assert not (tmp_path / "o").exists()


def test_plan_batches_covers_every_realization_once():
    for n, b in ((7, 3), (7, 0), (7, 7), (7, 10), (1, 1)):
        plan = ensemble.plan_batches(n, b)
        flat = [int(r) for batch in plan for r in batch]
        assert flat == list(range(n))
        assert all(len(batch) == (b or n) for batch in plan[:-1])
