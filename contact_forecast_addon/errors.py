"""The one exception the add-on raises for people: what was wrong, with which object, what to do."""
from __future__ import annotations


class ForecastError(Exception):
    """A bad input or a failed step, explained for the animator.

    Operators turn it into an error report and change nothing; batch scripts see it as an exception
    (and a non-zero exit when uncaught). The message is one or two plain sentences.
    """


class ForecastCancelled(ForecastError):
    """The user cancelled the forecast (Esc, or a progress callback that returned False): nothing in
    the file was changed."""
