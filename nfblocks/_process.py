"""Whether a process still runs: :func:`alive` (used to clean up after
processes that were killed, and by workers to follow their parent)."""

from __future__ import annotations

import os

__all__ = ['alive']


def alive(pid):
    """Whether a process ``pid`` exists (one of another user counts).

    Examples
    --------
    >>> import os
    >>> alive(os.getpid())
    True
    """
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:                 # PermissionError: another user's
        return True
    return True
