"""`show` on a sightings hypothesis: the origins' effective sample size and heaviest weight, as a run weighs them.

Oracles: a find far less precise than the candidates' spread leaves the weights uniform (ESS = candidates, the
heaviest 1 / candidates); a precise one concentrates them; the figures are those of the weights themselves
(1 / sum(w^2), max w) of the pool the run's seeding draws (:func:`tisearch.search.sightings.with_pools`).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import demo_sightings


@pytest.mark.usefixtures("cpu_env")
def test_show_prints_the_origins_ess_and_heaviest_weight(tmp_path, capsys):
    from tisearch.cli import main
    from tisearch.config.hypotheses import sightings_weights
    from tisearch.config.scenario import load_scenario

    (tmp_path / "vague.toml").write_text(demo_sightings(2000, 20000.0))
    (tmp_path / "sharp.toml").write_text(demo_sightings(2000, 5.0))
    vague = sightings_weights(load_scenario(tmp_path / "vague.toml"))[0]
    assert vague["candidates"] == 2000
    assert vague["ess"] == pytest.approx(2000, rel=1e-3) and vague["max_weight"] == pytest.approx(1 / 2000, rel=1e-2)
    capsys.readouterr()
    assert main(["show", str(tmp_path / "sharp.toml")]) == 0
    out = capsys.readouterr().out
    sharp = sightings_weights(load_scenario(tmp_path / "sharp.toml"))[0]
    assert 1.0 <= sharp["ess"] < 0.2 * 2000 and sharp["max_weight"] > 10 / 2000
    assert sharp["ess"] >= 1.0 / sharp["max_weight"] - 1e-9  # 1 / sum(w^2) >= 1 / max(w) for weights summing to 1
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("origins"))
    assert f"ESS {sharp['ess']:.1f} of 2000, heaviest {sharp['max_weight']:.4f}" in line


def test_the_figures_are_the_run_seedings_pool(tmp_path):
    """The same drifter and stream as the run's seeding (assemble.mixture_seeding): the pool's weights again."""
    import tempfile
    from pathlib import Path

    from tisearch.config.assemble import prepare_drift
    from tisearch.config.hypotheses import components, sightings_weights
    from tisearch.config.scenario import load_scenario
    from tisearch.search.drift import Drifter
    from tisearch.search.seeding import realization_rng
    from tisearch.search.sightings import SIGHTINGS_STREAM, with_pools

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "s.toml"
        p.write_text(demo_sightings(2000, 10.0))
        sc = load_scenario(p)
    got = sightings_weights(sc)[0]
    plane, flow, *_ = prepare_drift(sc, sc.windows(0)[-1][1])
    dr = Drifter(flow, sc.drift.method, sc.drift.dt_s, sc.drift.tolerance_m, diffusivity_m2s=sc.drift.diffusivity)
    (c,) = with_pools(components(sc.hypotheses, sc.splash.time, plane, None), plane, dr, sc.drift.dt_s,
                      realization_rng(sc.ensemble.seed, 0, SIGHTINGS_STREAM))
    w = c.pool.weights
    assert got["ess"] == pytest.approx(1.0 / np.sum(w**2), rel=1e-12) and got["max_weight"] == w.max()
