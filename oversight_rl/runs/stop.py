"""A run stopped by a signal: Ctrl-C (SIGINT) and SIGTERM (``kill``, Slurm's time limit or
preemption) end the same way, each with its status and exit code (128 + the signal number).

Training defers both to the end of its round (:class:`~oversight_rl.training.loop.InterruptGuard`);
every other command stops at once on either (:func:`terminate_like_interrupt`).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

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
