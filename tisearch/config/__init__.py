"""Settings: the scenario schema (every key, its default, unit and check), loading TOML, and
assembling a scenario into the frozen setup the engine runs."""
