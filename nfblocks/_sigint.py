"""Holding back Ctrl-C: :func:`sigint_held`.

Used where a ``KeyboardInterrupt`` raised at an arbitrary point would do
harm: around CyRK's C calls (the compiled backend checks between slices)
and around the few system calls that create or rename a temporary file.
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ['sigint_held']


@contextlib.contextmanager
def sigint_held():
    """Within the block, Ctrl-C (SIGINT) appends to the yielded list
    instead of raising; Python's handler is back afterwards.

    Only in the main thread and only while Python's default SIGINT handler
    is installed (a handler of the user's is left alone); otherwise the
    list stays empty and nothing changes.

    Examples
    --------
    >>> import os, signal
    >>> before = signal.signal(signal.SIGINT, signal.default_int_handler)
    >>> with sigint_held() as hits:
    ...     os.kill(os.getpid(), signal.SIGINT)
    >>> hits
    [2]
    >>> _ = signal.signal(signal.SIGINT, before)   # (SIG_IGN in a background job)
    """
    hits = []
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield hits
        return
    signal.signal(signal.SIGINT, lambda signum, frame: hits.append(signum))
    try:
        yield hits
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
