"""Fixtures shared by several test modules."""

import gc
import signal
import weakref

import pytest


@pytest.fixture
def sigint_raises():
    """SIGINT raises KeyboardInterrupt during the test, as in an interactive shell. A shell that
    starts a command in the background (``cmd &``, nohup) ignores SIGINT for it, and Python then
    leaves it ignored, so a test that interrupts itself with SIGINT would see nothing happen."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


class ReleaseWatch:
    """The diagrams a module's ``release_diagram`` was called with (weak references)."""

    def __init__(self):
        self.refs = []

    def freed(self) -> bool:
        """Collect garbage; True if every diagram released so far is gone."""
        gc.collect()
        return all(ref() is None for ref in self.refs)


@pytest.fixture
def released_diagrams(monkeypatch):
    """``watch(module)`` -> a :class:`ReleaseWatch`: from then on ``module.release_diagram``
    still releases, and the watch gains a weak reference to each diagram it releases."""

    def watch(module):
        seen, real_release = ReleaseWatch(), module.release_diagram

        def release(diagram):
            seen.refs.append(weakref.ref(diagram))
            real_release(diagram)

        monkeypatch.setattr(module, "release_diagram", release)
        return seen

    return watch
