"""What the blocks of a loop declare that :func:`nfblocks.simulate` reads:
their params (the names, and those several blocks declare with different
defaults), their breakpoints and their step bound.

:mod:`nfblocks.engine.simulation` exports the public names.
"""

from __future__ import annotations

import math

import numpy as np
import control as ct

from ..blocks._block import Block, leaves


class ParamCollisionWarning(UserWarning):
    """Two blocks of a loop declare the same param name with different
    defaults: python-control merges a loop's params into one dict, so both
    blocks see one value."""


def param_collisions(sys):
    """``{name: [block names]}`` of the params that several blocks of
    ``sys`` declare with different defaults."""
    seen = {}
    for leaf in leaves(sys):
        if isinstance(leaf, Block):
            for key, spec in leaf.param_specs.items():
                seen.setdefault(key, []).append((leaf.name, spec.default))
    out = {}
    for key, users in seen.items():
        first = users[0][1]
        if any(np.shape(v) != np.shape(first) or not np.array_equal(v, first)
               for _, v in users[1:]):
            out[key] = [name for name, _ in users]
    return out


def declared_params(sys):
    """The params the blocks of ``sys`` declare, each bare and qualified by
    its block's name (``'rate'``, ``'b2.rate'``); None when a nonlinear
    leaf is not a :class:`~nfblocks.Block` (it may read any name)."""
    names = set()
    for leaf in leaves(sys):
        if isinstance(leaf, Block):
            names.update(leaf.params)
            names.update(f'{leaf.name}.{k}' for k in leaf.params)
        elif isinstance(leaf, ct.NonlinearIOSystem):
            return None
    return names


def _check_param_names(sys, params):
    """Refuse a params key that no block declares (a typo would otherwise
    run the defaults without a word), when every nonlinear leaf is a
    :class:`~nfblocks.Block` (other systems may read undeclared params)."""
    names = declared_params(sys)
    if names is None:
        return
    unknown = sorted(k for k in params if k not in names)
    if unknown:
        qualified = sorted(k for k in names if '.' in k)
        known = sorted(k for k in names if '.' not in k)
        example = qualified[0] if qualified else 'block.param'
        raise ValueError(
            f"params {unknown} are not params of any block of {sys.name!r}; "
            f"its blocks declare {known} (a name qualified by a "
            f"block's, such as {example!r}, sets that block's alone)")


def solver_hints(sys):
    """Breakpoints and step bound declared by the blocks of ``sys``.

    Blocks declare ``breakpoints`` (times where their functions jump, e.g.
    a disturbance window or a payload switch) and ``max_step`` (a step that
    resolves an oscillating signal); see :class:`nfblocks.Block`.

    Returns
    -------
    breakpoints : tuple of float
    max_step : float (``inf`` when no block bounds it)
    """
    bps, step = set(), math.inf
    for leaf in leaves(sys):
        if isinstance(leaf, Block):
            bps.update(leaf.breakpoints)
            step = min(step, leaf.max_step)
    return tuple(sorted(bps)), step
