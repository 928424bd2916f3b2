"""Shared test configuration: deterministic hypothesis, headless matplotlib, Python's SIGINT handler."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "pictl",
    derandomize=True,  # seeded: the same examples on every run
    deadline=None,
    max_examples=40,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("pictl")


def pytest_configure(config: object) -> None:
    """Ctrl-C tests see what a terminal gives them, however pytest was started.

    A shell starts background jobs (``cmd &``, ``nohup``) with SIGINT ignored, and Python then
    keeps it ignored: the interrupt tests would see no KeyboardInterrupt, and the command-line
    children they start would inherit the ignored signal. Python's own handler is put back
    here; exec resets a handled signal to its default, so the children get it too.
    """
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
