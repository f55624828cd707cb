"""Sweep settings: grids and seeded random samples."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from .._checks import floats, integer
from ..io import plain as _plain


# ---------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------

def _check_name(name):
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"setting names must be identifiers (param names), "
                         f"got {name!r}")


class Grid(Sequence):
    """The cartesian product of lists of values (see :func:`grid`).

    Attributes
    ----------
    axes : dict
        ``{name: [values]}`` (plain Python values).
    """

    def __init__(self, axes):
        self.axes = {}
        for name, values in axes.items():
            _check_name(name)
            if isinstance(values, (str, bytes, Mapping)) or np.ndim(
                    values) == 0 and not isinstance(values, (list, tuple)):
                raise TypeError(f"grid axis {name!r} must be a list of "
                                f"values, got {values!r}")
            vals = [_plain(v) for v in (values.tolist() if isinstance(
                values, np.ndarray) else values)]
            if not vals:
                raise ValueError(f"grid axis {name!r} is empty")
            self.axes[name] = vals
        self._shape = tuple(len(v) for v in self.axes.values())

    @property
    def shape(self):
        """The number of values of each axis."""
        return self._shape

    def __len__(self):
        return math.prod(self._shape) if self.axes else 0

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        n = len(self)
        i = int(i)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError('grid index out of range')
        idx = np.unravel_index(i, self._shape)
        return {k: v[j] for (k, v), j in zip(self.axes.items(), idx)}

    def __repr__(self):
        body = ', '.join(f'{k}={v!r}' for k, v in self.axes.items())
        return f'grid({body})'


def grid(axes=None, /, **kwargs):
    """The cartesian product of lists of param values.

    Parameters
    ----------
    axes : dict, optional
        ``{name: [values]}``; or give them as keywords.
    **kwargs
        ``name=[values]``: each value a number or an array (a nested list)
        of the param's shape; a 2-D array gives one value per row.

    Returns
    -------
    Grid
        A sequence of setting dicts, in :func:`itertools.product` order (the
        last name varies fastest).

    Examples
    --------
    >>> g = grid(Kv=[10, 20], Df=[[1.8, 1.5], [3.6, 3.0]])
    >>> len(g), g.shape
    (4, (2, 2))
    >>> g[1]
    {'Kv': 10, 'Df': [3.6, 3.0]}
    """
    merged = dict(axes or {})
    merged.update(kwargs)
    return Grid(merged)


class Distribution:
    """A distribution of one param value (see :func:`uniform`, ...).

    Subclasses implement ``draw(rng)`` with a :class:`numpy.random.Generator`
    and ``spec()`` (a plain description, for records and ``repr``).
    """

    def draw(self, rng):                        # pragma: no cover
        raise NotImplementedError

    def spec(self):                             # pragma: no cover
        raise NotImplementedError

    def __repr__(self):
        kind, args = self.spec()
        return f"{kind}({', '.join(repr(a) for a in args)})"


def _shape_of(kind, size, *arrays):
    """The shape of a draw: ``size`` (an integer >= 1 or a tuple of them),
    else that of the arrays broadcast together."""
    if size is None:
        return np.broadcast(*arrays).shape
    if isinstance(size, tuple):
        return tuple(integer(f'{kind}: size entry', k, minimum=1)
                     for k in size)
    return (integer(f'{kind}: size', size, minimum=1),)


class _Uniform(Distribution):
    def __init__(self, low, high, size=None, log=False):
        kind = 'loguniform' if log else 'uniform'
        self.low = floats(f'{kind}: low', low)
        self.high = floats(f'{kind}: high', high)
        self.size, self.log = size, log
        self.shape = _shape_of(kind, size, self.low, self.high)
        if not (np.all(np.isfinite(self.low)) and np.all(
                np.isfinite(self.high)) and np.all(self.high >= self.low)):
            raise ValueError(f"uniform needs finite low <= high, got "
                             f"{low!r}, {high!r}")
        if log and not np.all(self.low > 0):
            raise ValueError(f"loguniform needs low > 0, got {low!r}")

    def draw(self, rng):
        lo, hi = (np.log(self.low), np.log(self.high)) if self.log else \
            (self.low, self.high)
        v = rng.uniform(lo, hi, size=self.shape)
        return np.exp(v) if self.log else v

    def spec(self):
        return ('loguniform' if self.log else 'uniform',
                [_plain(self.low), _plain(self.high)])


class _Normal(Distribution):
    def __init__(self, mean, std, size=None):
        self.mean = floats('normal: mean', mean)
        self.std = floats('normal: std', std)
        self.shape = _shape_of('normal', size, self.mean, self.std)
        if not (np.all(np.isfinite(self.mean)) and np.all(
                np.isfinite(self.std)) and np.all(self.std >= 0)):
            raise ValueError(f"normal needs a finite mean and std >= 0, got "
                             f"{mean!r}, {std!r}")

    def draw(self, rng):
        return rng.normal(self.mean, self.std, size=self.shape)

    def spec(self):
        return 'normal', [_plain(self.mean), _plain(self.std)]


class _Choice(Distribution):
    def __init__(self, values):
        if isinstance(values, (str, bytes, Mapping)) or not isinstance(
                values, Iterable):
            raise TypeError(f"choice needs a list of values, got {values!r}")
        self.values = [_plain(v) for v in values]
        if not self.values:
            raise ValueError("choice needs at least one value")

    def draw(self, rng):
        return self.values[int(rng.integers(len(self.values)))]

    def spec(self):
        return 'choice', [self.values]


def uniform(low, high, size=None):
    """Uniform on ``[low, high)``.

    Parameters
    ----------
    low, high : float or array_like
        The bounds (finite numbers, ``low <= high``).
    size : int or tuple of int, optional
        Draw an array param entry by entry (e.g. ``masses``): ``size``
        entries (each an integer >= 1); default the shape of ``low`` and
        ``high``.

    Raises
    ------
    TypeError
        A bound is not a number (a string is refused) or ``size`` is not an
        integer.
    ValueError
        The bounds are not finite with ``low <= high``, or ``size < 1``.
    """
    return _Uniform(low, high, size)


def loguniform(low, high, size=None):
    """Log-uniform on ``[low, high)`` (``low > 0``): for gains over decades
    (``size`` as in :func:`uniform`)."""
    return _Uniform(low, high, size, log=True)


def normal(mean, std, size=None):
    """Normal with ``mean`` and standard deviation ``std`` (finite numbers,
    ``std >= 0``; ``size`` as in :func:`uniform`)."""
    return _Normal(mean, std, size)


def choice(values):
    """One of ``values``, each equally likely."""
    return _Choice(values)


class Samples(Sequence):
    """``n`` seeded random settings (see :func:`samples`).

    Attributes
    ----------
    n, seed : int
    distributions : dict
        ``{name: Distribution or fixed value}``.
    """

    def __init__(self, n, distributions, seed=0):
        integer('n', n, minimum=1, meaning='the number of settings')
        integer('seed', seed, minimum=0)
        for name in distributions:
            _check_name(name)
        self.n, self.seed = int(n), int(seed)
        self.distributions = dict(distributions)

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(self.n))]
        i = int(i)
        if i < 0:
            i += self.n
        if not 0 <= i < self.n:
            raise IndexError('samples index out of range')
        rng = np.random.default_rng(
            np.random.SeedSequence(self.seed, spawn_key=(i,)))
        return {k: _plain(d.draw(rng)) if isinstance(d, Distribution)
                else _plain(d) for k, d in self.distributions.items()}

    def __repr__(self):
        body = ', '.join(f'{k}={v!r}' for k, v in self.distributions.items())
        return f'samples({self.n}, {body}, seed={self.seed})'


def samples(n, seed=0, **distributions):
    """``n`` random settings, reproducible from ``seed``.

    Parameters
    ----------
    n : int
        Number of runs.
    seed : int, optional
        Run ``i`` draws from ``numpy.random.default_rng(SeedSequence(seed,
        spawn_key=(i,)))``: the settings depend on ``seed`` and ``i`` only
        (not on the worker count, nor on ``n``).
    **distributions
        ``name=`` a :class:`Distribution` (:func:`uniform`, :func:`normal`,
        :func:`loguniform`, :func:`choice`), or a fixed value; drawn in the
        order given.

    Returns
    -------
    Samples

    Examples
    --------
    >>> s = samples(3, masses=uniform(0.8, 1.2, size=2), seed=1)
    >>> len(s), len(s[0]['masses'])
    (3, 2)
    >>> s[2] == samples(5, masses=uniform(0.8, 1.2, size=2), seed=1)[2]
    True
    """
    return Samples(n, distributions, seed)
