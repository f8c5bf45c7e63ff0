"""Ctrl-C ends a command within a second, even while it is inside a long C call.

Python runs its SIGINT handler only between bytecodes, so an interrupt that arrives inside one
long call into C (an Ipopt iteration and its MUMPS factorisation, a large CasADi VM evaluation)
waits for that call to return. :func:`exit_promptly` lets the main thread unwind as usual when
it can, within :data:`GRACE_S` seconds (the command then prints ``symmo: interrupted`` and
returns 130 itself). When it cannot, a watchdog thread, woken at once by the signal through
:func:`signal.set_wakeup_fd`, removes the temporary files of unfinished atomic writes, prints
the same line and ends the process with code 130. Outputs are only ever renamed into place
complete, so nothing half-written is left either way.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

#: Seconds the main thread has to unwind after Ctrl-C before the process is ended for it.
GRACE_S = 0.5
EXIT_INTERRUPTED = 130
MESSAGE = "symmo: interrupted"


@contextlib.contextmanager
def exit_promptly(grace: float | None = GRACE_S):
    """While the body runs, Ctrl-C ends the process within ``grace`` seconds (None: no watchdog).

    Commands that must shut down other processes on Ctrl-C (a dask cluster's workers) pass None:
    they unwind at their own pace. Outside the main thread this does nothing (signals reach
    only the main thread).
    """
    if grace is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    try:
        previous = signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    except ValueError:  # not the main interpreter
        os.close(read_end)
        os.close(write_end)
        yield
        return
    finished = threading.Event()
    watchdog = threading.Thread(target=_watch, args=(read_end, finished, grace), daemon=True)
    watchdog.start()
    try:
        yield
    finally:
        finished.set()
        signal.set_wakeup_fd(previous)
        os.close(write_end)  # the watchdog reads end-of-file and returns
        watchdog.join(timeout=1.0)
        os.close(read_end)


def _watch(read_end: int, finished: threading.Event, grace: float) -> None:
    from symmo.io.output import remove_open_temporaries

    while True:
        try:
            data = os.read(read_end, 64)
        except OSError:
            return
        if not data or finished.is_set():
            return
        if signal.SIGINT in data and not finished.wait(grace):
            remove_open_temporaries()
            print(MESSAGE, file=sys.stderr, flush=True)
            os._exit(EXIT_INTERRUPTED)
