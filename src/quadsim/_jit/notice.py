"""Say on stderr when quadsim compiles, so that a first run does not look like a hang.

numba compiles a loop the first time it meets a new variant (body,
integrator, controller...) and caches the machine code on disk
(:mod:`quadsim._jit.cache`); that first compile takes from a few seconds to
about a minute. A listener on numba's ``numba:compile`` event, which numba
fires only when it really compiles (not when it loads from the cache), starts a
timer when an outermost compile of a quadsim function begins. If the compile
is still running after :data:`NOTICE_DELAY` seconds, one line goes to stderr::

    quadsim: compiling engine.kernels.fly (first use of this variant; cached for later
    runs) ... done in 41.2 s

(one line on the terminal).

numba's warnings raised while it compiles quadsim's own functions (such as
``NumbaIRAssumptionWarning``, which asks the user to report numba's internal
checks to numba) are not shown: they concern numba, not the flight.
"""

from __future__ import annotations

import sys
import threading
import time
import warnings

from numba.core import event
from numba.core.errors import NumbaWarning

from quadsim._jit.cache import LOCATION

#: Seconds a compile runs before the notice is printed (short compiles stay silent).
NOTICE_DELAY = 1.0


def _is_quadsim(dispatcher) -> bool:
    module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
    return module == "quadsim" or module.startswith("quadsim.")


def _name(dispatcher) -> str:
    function = dispatcher.py_func
    return f"{function.__module__.removeprefix('quadsim.')}.{function.__qualname__}"


class CompileNotice(event.Listener):
    """The listener: one line for each outermost compile that takes long.

    Parameters
    ----------
    stream : file-like, optional
        Where the line goes; default ``sys.stderr`` at the time of printing.
    delay : float
        Seconds before the line is printed.
    """

    def __init__(self, stream=None, delay: float = NOTICE_DELAY):
        self._stream = stream
        self._delay = delay
        self._local = threading.local()
        self._lock = threading.Lock()

    def _write(self, text: str) -> None:
        stream = self._stream if self._stream is not None else sys.stderr
        with self._lock:
            stream.write(text)
            stream.flush()

    def on_start(self, ev) -> None:
        state = self._local
        depth = getattr(state, "depth", 0)
        state.depth = depth + 1
        if depth or not _is_quadsim(ev.data["dispatcher"]):
            return
        quiet = warnings.catch_warnings()
        quiet.__enter__()
        warnings.simplefilter("ignore", NumbaWarning)
        # The record is shared with the timer's thread, so it is not thread-local.
        record = {"started": time.perf_counter(), "printed": False, "quiet": quiet}
        name = _name(ev.data["dispatcher"])
        why = (
            "first use of this variant; cached for later runs"
            if LOCATION.persistent
            else "no writable cache folder: every run compiles"
        )

        def announce() -> None:
            record["printed"] = True
            self._write(f"quadsim: compiling {name} ({why}) ...")

        record["timer"] = threading.Timer(self._delay, announce)
        record["timer"].daemon = True
        record["timer"].start()
        state.record = record

    def on_end(self, ev) -> None:
        state = self._local
        state.depth -= 1
        record = getattr(state, "record", None)
        if state.depth or record is None:
            return
        state.record = None
        record["timer"].cancel()
        record["timer"].join()
        record["quiet"].__exit__(None, None, None)
        if record["printed"]:
            self._write(f" done in {time.perf_counter() - record['started']:.1f} s\n")


LISTENER = CompileNotice()
event.register("numba:compile", LISTENER)
