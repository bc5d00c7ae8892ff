"""The jobs behind the CLI verbs: ``run``, ``drift``, ``mixing``."""
