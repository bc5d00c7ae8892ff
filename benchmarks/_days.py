"""The benchmarks' common scenario cut: a scenario's first days, delay 0, a number of realizations."""


def first_days(scenario: str, realizations: int, days: int = 0):
    """The scenario ``scenario`` (name or path) with ``realizations``, delay 0 and only its first ``days``
    search days (0: all), their fleets and reported areas."""
    from tisearch.config.scenario import load_scenario, with_overrides

    sc = with_overrides(load_scenario(scenario), **{"ensemble.realizations": realizations, "search.delays_days": [0]})
    if days:
        kept = sc.search.days[:days]
        sc = with_overrides(sc, **{"search.days": kept, "search.aircraft": sc.search.aircraft[:days],
                                   "reported_areas": [r for r in sc.reported_areas if r.day in kept]})
    return sc
