"""Typed errors. Library code raises these; only the CLI turns them into a message."""

from __future__ import annotations


class TisearchError(Exception):
    """Base of every error the CLI reports as one line with exit status 2."""


class InputError(TisearchError):
    """Bad input: names the file, the field and what was expected.

    Parameters
    ----------
    file : str
        The file (or option) the bad value came from.
    field : str
        The variable, key or column at fault.
    expected : str
        What was expected there.
    got : object, optional
        What was found instead.
    """

    def __init__(self, file, field: str, expected: str, got=None):
        self.file, self.field, self.expected, self.got = str(file), field, expected, got
        msg = f"{self.file}: {field}: expected {expected}"
        if got is not None:
            msg += f", got {got}"
        super().__init__(msg)


class BackendError(TisearchError):
    """The requested compute backend cannot be had."""


class NumericalError(TisearchError):
    """A NaN or infinity appeared in a stage of the simulation; nothing of it was kept.

    Parameters
    ----------
    when : str
        The simulated time (date and seconds after the splash), or where it was found.
    stage : str
        The stage of the step (``drift (targets)``, ``density``, ``mdsmc step (aircraft)``...).
    what : str
        The quantity that went non-finite.
    count : int
        How many values.
    """

    def __init__(self, when: str, stage: str, what: str, count: int):
        self.when, self.stage, self.what, self.count = when, stage, what, int(count)
        super().__init__(f"numerical failure at {when}, stage {stage}: {self.count} non-finite {what}; "
                         "nothing of this batch was written")
