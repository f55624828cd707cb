"""What the FMI 2.0 access (:mod:`._fmi`) and the FMI 3.0 adapter
(:mod:`._fmi3`) share (not public API): the status codes and interface
kinds, the error classes of :mod:`nfblocks.fmu`, ``fmi2EventInfo`` and the
per-instance log that the FMUs' logger callbacks write to.

Both modules import from here and :mod:`._fmi` imports :mod:`._fmi3`, never
the other way: the exception classes are defined once, here, and are the
same objects wherever they are imported from.
"""

from __future__ import annotations

import ctypes
from ctypes import c_double, c_int

__all__ = ['FMUError', 'FMULoadError', 'FMUValueError', 'FMUCallError', 'FMUTerminated',
           'STATUS', 'ME', 'CS', 'EventInfo', 'FMI2_LAST_SUCCESSFUL_TIME', 'FMI2_TERMINATED']

STATUS = ('OK', 'Warning', 'Discard', 'Error', 'Fatal', 'Pending')
ME, CS = 0, 1
#: fmi2StatusKind values
FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 2, 3


def _restore_error(cls, args, state):
    err = Exception.__new__(cls)
    err.args = args
    err.__dict__.update(state)
    return err


class FMUError(RuntimeError):
    """Something went wrong with an FMU: the base class of nfblocks.fmu's errors.

    A :class:`RuntimeError`.  The subclasses say what:

    * :class:`FMULoadError` -- the file cannot be used (missing, not an FMU,
      broken model description, no binary for this platform, an interface
      or feature that the caller needs is missing); also a
      :class:`ValueError`, since the path given is a bad argument;
    * :class:`FMUValueError` -- a parameter, start value or variable name
      given for the FMU is refused before it reaches the FMU; also a
      :class:`ValueError`;
    * :class:`FMUCallError` -- an FMI function returned ``fmi2Discard``,
      ``fmi2Error`` or ``fmi2Fatal``.

    Attributes
    ----------
    path : str or None
        The FMU file (absolute path) when known.
    function : str or None
        The FMI function that failed (:class:`FMUCallError` only).
    status : str or None
        ``'Discard'``, ``'Error'`` or ``'Fatal'`` (:class:`FMUCallError` only).
    time : float or None
        Simulation time of the failure, when there was one.
    messages : list of str
        The FMU's last log messages.
    """

    function = None
    status = None
    time = None

    def __init__(self, message, *, path=None):
        super().__init__(message)
        self.path = path
        self.messages = []

    def __reduce__(self):
        # the subclasses' constructors take other arguments than the message
        return (_restore_error, (type(self), self.args, dict(self.__dict__)))


class FMULoadError(FMUError, ValueError):
    """The FMU file cannot be used: the message names the file and the
    problem.  Also a :class:`ValueError`."""

    def __init__(self, path, problem, who='nfblocks.fmu'):
        where = f"the FMU {path!r}" if path is not None else "the FMU"
        super().__init__(f"{who}: {where} {problem}", path=path)


class FMUValueError(FMUError, ValueError):
    """A value or a variable name given for an FMU is refused (non-finite,
    of the wrong type, or a variable that cannot be used that way); the
    message names the variable.  Also a :class:`ValueError`."""


class FMUCallError(FMUError):
    """An FMI call returned ``fmi2Discard``, ``fmi2Error`` or ``fmi2Fatal``
    (or ``fmi2Instantiate`` returned NULL); the message names that function."""

    def __init__(self, function, status, time=None, messages=(), instance='', path=None,
                 detail=None):
        self.function = function
        self.status = STATUS[status] if isinstance(status, int) and 0 <= status < 6 \
            else str(status)
        where = f" at t = {time:.9g}" if time is not None else ""
        who = f" (instance {instance!r}" if instance else ""
        if path is not None:
            who = (who + " of " if who else " (") + f"the FMU {path!r})"
        elif who:
            who += ")"
        msgs = list(messages)
        log = ("; FMU log: " + " | ".join(msgs[-5:])) if msgs else ""
        text = detail or f"{function} returned fmi2{self.status}"
        super().__init__(f"{text}{where}{who}{log}", path=path)
        self.time = time
        self.messages = msgs


class FMUTerminated(UserWarning):
    """An FMU asked to end the simulation (``fmi2Discard`` from
    ``fmi2DoStep`` with the ``fmi2Terminated`` status set): the run ends
    there with what it computed, and this warning says when."""


# ---------------------------------------------------------------- log messages
_logs: dict = {}          # instance name -> deque of messages


def _logger(env, instance_name, status, category, message):
    name = instance_name.decode('utf-8', 'replace') if instance_name else ''
    log = _logs.get(name)
    if log is None:      # not ours: behave like fmpy's default logger
        from fmpy.fmi2 import printLogMessage
        printLogMessage(env, instance_name, status, category, message)
        return
    text = message.decode('utf-8', 'replace') if message else ''
    label = STATUS[status] if 0 <= status < 6 else str(status)
    log.append(f"[{label}] {text}")


class EventInfo(ctypes.Structure):
    """fmi2EventInfo."""
    _fields_ = [('newDiscreteStatesNeeded', c_int), ('terminateSimulation', c_int),
                ('nominalsOfContinuousStatesChanged', c_int),
                ('valuesOfContinuousStatesChanged', c_int),
                ('nextEventTimeDefined', c_int), ('nextEventTime', c_double)]
