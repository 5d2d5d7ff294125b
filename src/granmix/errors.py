"""The errors granmix raises, as types.

Every error a user can cause is a :class:`ParameterError` (a ``ValueError``)
that carries the parameter it is about in ``.param`` and its reason in
``.reason``; ``str(exc)`` is the one line the command line prints,
``"param: reason"``.  Callers that need the parameter read ``.param``; they
never parse the message.

:class:`SpecError` (a sweep spec), :class:`StoreError` (a sweep store or a
cache that belongs to another run) and :class:`OutputError` (a file granmix
may not or cannot write) are parameter errors too: the command line turns
all of them into one line on stderr and exit status 2.
"""

from __future__ import annotations

import numbers

__all__ = ["GranmixError", "ParameterError", "SpecError", "StoreError", "OutputError",
           "NoSteadyStateError", "WorkerError", "RecordWarning"]


def _short(value) -> str:
    """``value`` as an error message shows it: its repr on one line, cut at 40
    characters; an integer of over 40 digits by its number of digits (Python
    refuses to print one of over 4,300)."""
    if isinstance(value, numbers.Integral) and abs(int(value)) > 10**40:
        try:
            digits = str(len(str(abs(int(value)))))
        except ValueError:
            digits = "over 4,300"
        sign = "a negative" if value < 0 else "an"
        return f"{sign} integer of {digits} digits"
    text = repr(value).replace("\n", " ")
    return text if len(text) <= 40 else text[:37] + "..."


class GranmixError(Exception):
    """Base class of granmix's own errors."""


class ParameterError(GranmixError, ValueError):
    """A parameter is outside its allowed range.

    The one-argument form ``ParameterError("alpha: why")`` of older code is
    still accepted: the text before the first colon is then the parameter.

    Parameters
    ----------
    param : str
        The parameter (option, spec key or argument name), e.g. ``"alpha"``.
    message : str
        Why it is refused, e.g. ``"restitution coefficients must lie in [0, 1]"``.
    """

    def __init__(self, param, message: str | None = None):
        if message is None:
            text = str(param)
            head, sep, tail = text.partition(":")
            if sep and head.strip() and len(head.split()) == 1:
                param, message = head.strip(), tail.strip()
            else:
                param, message = "", text
        self.param = str(param)
        self.reason = str(message)
        super().__init__(str(self))

    def __str__(self) -> str:
        return f"{self.param}: {self.reason}" if self.param else self.reason

    def __reduce__(self):
        return (type(self), (self.param, self.reason))


class SpecError(ParameterError):
    """A sweep spec is invalid; ``where`` is its file and line (``str`` starts with it)."""

    def __init__(self, param, message: str | None = None, where: str = ""):
        self.where = where
        super().__init__(param, message)

    def __str__(self) -> str:
        text = super().__str__()
        return f"{self.where}: {text}" if self.where else text

    def __reduce__(self):
        return (type(self), (self.param, self.reason, self.where))


class StoreError(ParameterError):
    """A store, cache or checkpoint belongs to another run, or another run holds it."""


class OutputError(ParameterError):
    """An output file cannot or may not be written (read-only, full, not ours, a device)."""


class NoSteadyStateError(ParameterError):
    """The theory proves there is no steady state to compute or simulate (exit status 1)."""


class WorkerError(GranmixError, RuntimeError):
    """A worker process of a run stopped abruptly (killed, for example for memory, or
    crashed; or, run from a script, the script's main code is not guarded by
    ``if __name__ == "__main__":``, which every spawned worker imports) (exit status 1)."""

    def __init__(self, message: str | None = None):
        super().__init__(message or (
            "workers: a worker process stopped abruptly (killed, for example for memory, "
            "or crashed); from a script of your own, put its main code under "
            "if __name__ == \"__main__\": (the workers are spawned and import it)"))


class RecordWarning(UserWarning):
    """A stored record failed its integrity check and is recomputed."""
