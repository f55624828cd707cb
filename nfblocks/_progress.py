"""One progress reporter for the package: a run's ``label: NN%`` and a
sweep's ``sweep: done/total runs`` are both a :class:`ProgressLine`."""

from __future__ import annotations

import sys as _sys
import time as _time

__all__ = ['ProgressLine']


class ProgressLine:
    """A line of progress on a stream (default stderr).

    On a terminal the line is rewritten in place: each time the progress
    passes another ``tty_step``, or ``tty_interval`` seconds after the last
    rewrite.  In a log (a file, a pipe) a line is printed each time the
    progress passes another ``log_step``, and, with ``heartbeat``, at least
    every ``heartbeat`` seconds, so that a log shows a long task alive
    without filling up.  :meth:`close` prints the last line, once.

    Parameters
    ----------
    text : callable
        ``text(frac) -> str``, the line at the fraction ``frac`` done.
    stream : file object, optional
    tty_step, tty_interval : float, optional
        The terminal's rewrites (None: not by this rule).
    log_step, heartbeat : float, optional
        The log's lines (None: not by this rule).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> p = ProgressLine(lambda f: f'job: {f:.0%}', out, log_step=0.5)
    >>> for k in range(5):
    ...     p.update(k / 4)
    >>> p.close()
    >>> out.getvalue().splitlines()
    ['job: 50%', 'job: 100%']
    """

    def __init__(self, text, stream=None, *, tty_step=None,
                 tty_interval=None, log_step=None, heartbeat=None):
        self.text, self.stream = text, stream or _sys.stderr
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self.tty_step, self.tty_interval = tty_step, tty_interval
        self.log_step, self.heartbeat = log_step, heartbeat
        step = tty_step if self.tty else log_step
        self.next = step if step is not None else float('inf')
        self.start = self.last = _time.perf_counter()
        self.frac = 0.0

    def update(self, frac):
        """Report ``frac`` done (the last line is :meth:`close`'s)."""
        self.frac = frac
        if frac >= 1:
            return
        now = _time.perf_counter()
        step = self.tty_step if self.tty else self.log_step
        every = self.tty_interval if self.tty else self.heartbeat
        due = frac >= self.next - 1e-12
        if due:
            while self.next <= frac + 1e-12:
                self.next += step
        if due or (every is not None and now - self.last >= every):
            self.last = now
            self._print(frac, end='' if self.tty else '\n')

    def close(self, frac=None):
        """Print the last line (at ``frac``, default the last reported, or
        1 when the task finished)."""
        self._print(self.frac if frac is None else frac, end='\n')

    def _print(self, frac, end):
        print(('\r' if self.tty else '') + self.text(frac), end=end,
              file=self.stream, flush=True)
