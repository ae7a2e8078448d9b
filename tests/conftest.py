"""Fixtures shared by several test modules."""

import signal

import pytest


@pytest.fixture
def sigint_raises():
    """SIGINT raises KeyboardInterrupt during the test, as in an interactive shell. A shell that
    starts a command in the background (``cmd &``, nohup) ignores SIGINT for it, and Python then
    leaves it ignored, so a test that interrupts itself with SIGINT would see nothing happen."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)
