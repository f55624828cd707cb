"""Argument checks shared by the whole package: one message per mistake.

Every public function and block factory checks its numeric arguments
through these few functions, so that the same mistake gets the same error
everywhere, naming the argument and the value, and saying what is allowed:

- a value of the wrong kind (a string, even a numeric one such as ``'1.8'``,
  a bool, ``None``, an object) is a :class:`TypeError`;
- a number that is not allowed (not finite, not > 0, the wrong size) is a
  :class:`ValueError`.

``name`` may carry the caller's name (``'cosimulate: dt'``); it is put at
the start of the message as given.

Examples
--------
>>> from nfblocks._checks import real, vector
>>> real('Lambda', 5, positive=True)
5.0
>>> real('Lambda', '5')
Traceback (most recent call last):
...
TypeError: Lambda must be a real number, got '5'
>>> vector('Kv', 2.0, 3)
array([2., 2., 2.])
>>> vector('Kv', [1, 2], 3)
Traceback (most recent call last):
...
ValueError: Kv must be a number or 3 numbers, got shape (2,)
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ['real', 'integer', 'floats', 'vector', 'window']


def _is_real(value):
    """A real number that is not a bool (numpy's scalar types included)."""
    return isinstance(value, (numbers.Real, np.integer, np.floating)) and \
        not isinstance(value, (bool, np.bool_))


def real(name, value, *, positive=False, nonnegative=False, finite=True):
    """``value`` as a float: a real number (bools and strings refused).

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : real number or 0-d array of one
    positive, nonnegative : bool, optional
        Require ``value > 0`` / ``value >= 0``.
    finite : bool, optional
        Require a finite value (default); with False, ``inf`` passes (NaN
        never does).

    Raises
    ------
    TypeError
        ``value`` is not a real number.
    ValueError
        It is NaN, infinite (with ``finite``) or out of the bounds asked.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if not _is_real(value):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if math.isnan(v) or (finite and not math.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and not v > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and not v >= 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def integer(name, value, *, minimum=None, meaning=None):
    """``value`` as an int: an integer (bools, floats and strings refused),
    ``>= minimum`` when given; ``meaning`` (what the number counts) goes
    into the message.

    Examples
    --------
    >>> integer('m', 5, minimum=1)
    5
    >>> integer('m', 0, minimum=1)
    Traceback (most recent call last):
    ...
    ValueError: m must be an integer >= 1, got 0
    >>> integer('n', 2.0, minimum=1, meaning='the number of joints')
    Traceback (most recent call last):
    ...
    TypeError: n must be an integer >= 1 (the number of joints), got 2.0
    """
    at_least = '' if minimum is None else f' >= {minimum}'
    if meaning:
        at_least += f' ({meaning})'
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (numbers.Integral, np.integer)):
        raise TypeError(f"{name} must be an integer{at_least}, got "
                        f"{value!r}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be an integer{at_least}, got "
                         f"{value!r}")
    return v


def floats(name, value, *, finite=False):
    """``value`` as a new float array: a number or an array of numbers
    (strings, bools, ``None`` and other objects refused, in any entry).

    With ``finite``, NaN and infinite entries are a ValueError.

    Examples
    --------
    >>> floats('q0', [0, 1.5])
    array([0. , 1.5])
    >>> floats('q0', ['0', 1])
    Traceback (most recent call last):
    ...
    TypeError: q0 must be a number or an array of numbers, got ['0', 1]
    """
    def bad():
        return TypeError(f"{name} must be a number or an array of numbers, "
                         f"got {value!r}")
    if isinstance(value, (str, bytes)):
        raise bad()
    try:
        arr = np.array(value)
    except (TypeError, ValueError):       # ragged nesting
        raise bad() from None
    if arr.dtype.kind == 'O':             # e.g. Fractions: each a real number
        if not all(_is_real(v) for v in arr.flat):
            raise bad()
    elif arr.dtype.kind not in 'iuf':     # strings, bools, complex, dates
        raise bad()
    arr = arr.astype(float)
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def vector(name, value, n, *, positive=False, nonnegative=False,
           finite=True, what='numbers'):
    """``value`` as a float array of shape ``(n,)``: a number (repeated)
    or ``n`` numbers.

    Parameters
    ----------
    name : str
    value : number or sequence of n numbers
    n : int
    positive, nonnegative : bool, optional
        Require every entry > 0 / >= 0.
    finite : bool, optional
        Require finite entries (default); with False, ``inf`` passes.
    what : str, optional
        What the ``n`` entries are, for the message (``'numbers (one per
        joint)'``).
    """
    arr = floats(name, value)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a number or {n} {what}, got shape "
                         f"{arr.shape}")
    if finite and not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {value!r}")
    if np.isnan(arr).any():
        raise ValueError(f"{name} must not be NaN, got {value!r}")
    if positive and not (arr > 0).all():
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and not (arr >= 0).all():
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return arr


def window(name, value, alternatives=''):
    """``value`` as a time window ``(start, end)`` of two finite numbers
    with ``end > start``.

    ``alternatives`` is added to the message of a value that is not a pair
    (``' or False'`` where False is also taken).

    Examples
    --------
    >>> window('window', [0, 2.5])
    (0.0, 2.5)
    >>> window('window', (3, 1))
    Traceback (most recent call last):
    ...
    ValueError: window must have end > start, got (3, 1)
    """
    try:
        w0, w1 = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (start, end){alternatives}, "
                         f"got {value!r}") from None
    w0, w1 = real(f'{name} start', w0), real(f'{name} end', w1)
    if not w1 > w0:
        raise ValueError(f"{name} must have end > start, got {value!r}")
    return (w0, w1)

