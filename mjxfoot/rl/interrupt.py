"""Ctrl-C (SIGINT) or a scheduler's SIGTERM ends a training run cleanly: the iteration in flight
finishes, the run checkpoints and exports its policy, and `--resume` continues from there, so
stopping a run loses nothing. A second Ctrl-C aborts at once (back to the last checkpoint)."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Set by the handler; the loop reads it between iterations."""

    def __init__(self):
        self.signal: str | None = None  # the name of the signal that asked, once one has

    @property
    def requested(self) -> bool:
        return self.signal is not None


@contextlib.contextmanager
def stop_on_signal(enabled: bool = True):
    """Within: SIGINT and SIGTERM set the yielded `StopRequest` instead of killing the process.
    Handlers can only be set from the main thread; elsewhere (or not `enabled`) signals keep
    their default effect."""
    stop = StopRequest()
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS}

    def handle(signum, frame):
        if stop.requested and signum == signal.SIGINT:
            raise KeyboardInterrupt  # the second Ctrl-C: the user wants out now
        stop.signal = signal.Signals(signum).name
        print(f"\nmjxfoot: {stop.signal}: stopping after this iteration with a checkpoint "
              "(--resume continues; Ctrl-C again aborts without it)", file=sys.stderr)

    for s in SIGNALS:
        signal.signal(s, handle)
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
