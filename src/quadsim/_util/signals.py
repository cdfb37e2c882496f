"""SIGTERM and SIGHUP handled as Ctrl-C is, so that every clean-up runs.

What ``timeout``, systemd and container runtimes send is SIGTERM, and a closed
terminal sends SIGHUP; by default either ends Python at once, leaving the
temporary file of an output half-written beside it. Inside
:func:`interrupts_on_termination` they raise :class:`Terminated` (a
``KeyboardInterrupt``) where the program is, so the clean-up that Ctrl-C runs
(temporary files and folders removed, an encoder closed, a sweep's chunks
left whole) runs for them too, and the command exits with 128 + the signal's
number, as a shell reports a process killed by it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

#: The signals handled as an interrupt, besides SIGINT (which Python already raises as one).
TERMINATION_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """The process was asked to stop by ``signum`` (SIGTERM or SIGHUP)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_received: list[int] = []


def last_signal() -> int:
    """The signal that interrupted this process last: SIGTERM, SIGHUP, or SIGINT (Ctrl-C)."""
    return _received[-1] if _received else int(signal.SIGINT)


def _raise(signum: int, frame) -> None:
    _received.append(signum)
    raise Terminated(signum)


@contextlib.contextmanager
def interrupts_on_termination() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated`.

    A signal the process ignores stays ignored (``nohup`` sets SIGHUP so), and
    outside the main thread, which alone can set handlers, nothing changes.
    """
    _received.clear()
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}
    for signum in TERMINATION_SIGNALS:
        if signal.getsignal(signum) is not signal.SIG_IGN:
            previous[signum] = signal.signal(signum, _raise)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def exit_status() -> int:
    """The exit status of a command that an interrupt ended: 128 + :func:`last_signal`."""
    return 128 + last_signal()
