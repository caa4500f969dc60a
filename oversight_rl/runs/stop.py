"""A run stopped by a signal: Ctrl-C (SIGINT) and SIGTERM (``kill``, Slurm's time limit or
preemption) end the same way, each with its status and exit code (128 + the signal number).

Training defers both to the end of its round (:class:`~oversight_rl.runs.stop.InterruptGuard`);
every other command stops at once on either (:func:`terminate_like_interrupt`).
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator

log = logging.getLogger(__name__)
STATUS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}


def exit_code(signum: int) -> int:
    """The shell's convention: 130 for SIGINT, 143 for SIGTERM."""
    return 128 + int(signum)


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by ``signum``, after it recorded where; the message is the line to show."""

    def __init__(self, message: str, signum: int = signal.SIGINT) -> None:
        super().__init__(message)
        self.signum = signal.Signals(signum)


class Terminated(KeyboardInterrupt):
    """SIGTERM outside training's deferral: stop at once, as Ctrl-C does."""

    signum = signal.SIGTERM


def signal_of(err: KeyboardInterrupt) -> signal.Signals:
    """The signal that raised ``err`` (SIGINT unless it says otherwise)."""
    return signal.Signals(getattr(err, "signum", signal.SIGINT))


def _raise_terminated(signum, frame) -> None:
    raise Terminated


@contextlib.contextmanager
def terminate_like_interrupt() -> Iterator[None]:
    """While inside, SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``); a no-op off
    the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


class InterruptGuard:
    """Ctrl-C (SIGINT) and SIGTERM handling for the training loop (a context manager; a no-op
    off the main thread).

    While ``deferring``, the first signal only sets ``requested`` (the loop stops at its next
    resumable point); otherwise, and at a second signal, it raises ``KeyboardInterrupt``.
    ``signum`` is the latest signal received (None before any).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = False
        self.deferring = False
        self.signum: signal.Signals | None = None
        self._previous: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
        self._previous = {}
        self.deferring = False

    def _handle(self, signum, frame) -> None:
        self.signum = signal.Signals(signum)
        if self.deferring and not self.requested:
            self.requested = True
            name = "Ctrl-C" if signum == signal.SIGINT else self.signum.name
            log.info("%s: stopping at the end of this round (%s again to stop now)", name, name)
            return
        raise KeyboardInterrupt
