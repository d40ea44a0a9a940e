"""Stopping a run cleanly on SIGINT (Ctrl-C) or SIGTERM (a batch system's kill).

``with StopOnSignals() as stop:`` installs handlers that only record the signal;
``stop()`` returns its number (0 while none came), and the simulation asks it after every
step, so the step in progress finishes, a checkpoint is written and the run returns. A
second signal of either kind while the first is being honoured raises KeyboardInterrupt
(a user who presses Ctrl-C twice means now). The previous handlers come back on exit.
Only the main thread can install handlers; elsewhere this does nothing.
"""

import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopOnSignals:
    """``signals``: which to catch; ``at_once``: the first one raises KeyboardInterrupt too
    (besides being recorded), for a caller that has no step to finish (a batch: its own
    handler also stops it when it started with SIGINT ignored, as a background job of a
    non-interactive shell does, and the record lets it raise again should a library
    waiting inside its loop swallow the first)."""

    def __init__(self, signals=SIGNALS, at_once=False):
        self.signals = tuple(signals)
        self.at_once = at_once
        self.signum = 0
        self._old = {}

    def __call__(self):
        return self.signum

    def _handle(self, signum, frame):
        first = not self.signum
        self.signum = signum
        if not first or self.at_once:
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in self.signals:
                self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old = {}
