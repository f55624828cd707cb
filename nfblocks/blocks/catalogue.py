"""The block catalogue, generated from the blocks' declarations.

:func:`catalogue` builds each bundled block with its defaults and writes
what it declares — signals, states, params with their defaults and
meanings, feedthrough, Jacobian, the paper's equations — as Markdown, so
the catalogue in ``docs/catalogue.md`` is never written by hand (a test
checks that the file equals this function's output).  It takes any
:class:`~nfblocks.Block`, so it documents a user's own blocks the same way.

Examples
--------
>>> import nfblocks as nfb
>>> from nfblocks.blocks.catalogue import describe
>>> print(describe(nfb.torque_sum(), 'torque_sum(Kv=20.0)').splitlines()[0])
### `torque_sum(Kv=20.0)`
"""

from __future__ import annotations

import numpy as np

from ._block import Block

__all__ = ['describe', 'catalogue', 'BUNDLED']


def _signals(labels):
    """``q[0], q[1], dq[0]`` -> ``q[i], dq[i]`` (i < n); others listed."""
    groups, order = {}, []
    for s in labels:
        base = s.split('[')[0] if s.endswith(']') and '[' in s else s
        if base not in groups:
            order.append(base)
        groups.setdefault(base, []).append(s)
    parts = []
    for base in order:
        items = groups[base]
        if len(items) > 1 or items[0] != base:
            parts.append(f'`{base}[·]` ({len(items)})')
        else:
            parts.append(f'`{base}`')
    return ', '.join(parts) or '–'


def _value(v):
    arr = np.asarray(v, dtype=float)
    if arr.ndim == 0:
        return f'{float(arr):g}'
    if arr.size > 12 or arr.ndim > 2:
        return f'array {arr.shape}'

    def row(r):
        return '[' + ', '.join(f'{x:g}' for x in r) + ']'
    if arr.ndim == 1:
        return f'`{row(arr)}`'
    return '`[' + ', '.join(row(r) for r in arr) + ']`'


def _jacobian(block):
    if not block.has_jacobian:
        return 'no'
    return {'analytic': 'yes', 'directional-derivative': "yes (the FMU's directional "
            "derivatives)", 'central-difference': 'no (central differences inside '
            'the block)'}[block.jacobian_kind]


def _events(ev):
    if ev is None:
        return '–'
    parts = []
    if ev.n:
        parts.append(f'{ev.n} indicator' + ('s' if ev.n > 1 else ''))
    if ev.times.size:
        parts.append(f'time events at {ev.times.tolist()}')
    if ev.start is not None:
        parts.append('a start of run')
    if ev.step is not None:
        parts.append('step events')
    return ', '.join(parts) or 'declared, none active'


def describe(block, title=None):
    """Markdown of one block's declaration.

    Parameters
    ----------
    block : Block
    title : str, optional
        Heading (default the block's name).

    Returns
    -------
    str
    """
    if not isinstance(block, Block):
        raise TypeError(f"block must be an nfblocks.Block, got {block!r}")
    doc = block.doc
    lines = [f'### `{title or block.name}`', '']
    if doc.get('summary'):
        lines += [doc['summary'][0].upper() + doc['summary'][1:] + '.', '']
    lines += [
        '| | |', '|---|---|',
        f'| inputs | {_signals(block.input_labels)} |',
        f'| outputs | {_signals(block.output_labels)} |',
        f'| states | {_signals(block.state_labels)} |',
        f'| paper | {doc.get("equations", "–").replace("|", chr(92) + "|")} |',
        f'| feedthrough | {int(block.feedthrough.sum())} of '
        f'{block.feedthrough.size} output/input pairs |',
        f'| analytic Jacobian | {_jacobian(block)} |',
        f'| events | {_events(block.events)} |',
        f'| breakpoints, max_step | {list(block.breakpoints) or "–"}, '
        f'{block.max_step:g} |', '']
    specs = block.param_specs
    if specs:
        lines += ['| param | default | meaning |', '|---|---|---|']
        for name, spec in specs.items():
            meaning = (spec.doc or '–').replace('|', '\\|')
            lines.append(f'| `{name}` | {_value(spec.default)} | '
                         f'{meaning} |')
        lines.append('')
    else:
        lines += ['No run-time params.', '']
    return '\n'.join(lines)


def _bundled():
    from types import SimpleNamespace
    from ..models.arm import TwoLinkArm
    from . import (ctpd, disturbances, error, loops, nfn, nn, plant,
                   reference, robust, saturation)
    nfb = SimpleNamespace(                  # the bundled blocks' factories
        TwoLinkArm=TwoLinkArm, arm_plant=plant.arm_plant,
        sinusoid_reference=reference.sinusoid_reference,
        quintic_reference=reference.quintic_reference,
        filtered_error=error.filtered_error, nfn_estimator=nfn.nfn_estimator,
        nn_estimator=nn.nn_estimator, robust_term=robust.robust_term,
        torque_sum=loops.torque_sum,
        torque_saturation=saturation.torque_saturation,
        ctpd_controller=ctpd.ctpd_controller,
        disturbance=disturbances.disturbance,
        Constant=disturbances.Constant)
    arm = nfb.TwoLinkArm()
    xf = [[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]]
    return [
        ('arm_plant(TwoLinkArm())', nfb.arm_plant(arm)),
        ('sinusoid_reference()', nfb.sinusoid_reference()),
        ('quintic_reference([0, 0], [1, 1])',
         nfb.quintic_reference([0, 0], [1, 1])),
        ('filtered_error(Lambda=5.0)', nfb.filtered_error(5.0)),
        ('nfn_estimator(Xf, Df=[1.8, 1.5], bound=2000.0, kappa=10.0)',
         nfb.nfn_estimator(xf, [1.8, 1.5], bound=2000.0, kappa=10.0)),
        ('nn_estimator()', nfb.nn_estimator()),
        ("robust_term('linear', 300.0)", nfb.robust_term('linear', 300.0)),
        ("robust_term('tanh', 50.0)", nfb.robust_term('tanh', 50.0)),
        ('torque_sum(Kv=20.0)', nfb.torque_sum(20.0)),
        ('torque_saturation(50.0, n=2)', nfb.torque_saturation(50.0, n=2)),
        ('ctpd_controller(TwoLinkArm())', nfb.ctpd_controller(arm)),
        ('disturbance(Constant(20.0))',
         nfb.disturbance(nfb.Constant(20.0))),
    ]


#: Factory calls of the bundled blocks in the catalogue (built on demand).
BUNDLED = ('arm_plant', 'sinusoid_reference', 'quintic_reference',
           'filtered_error', 'nfn_estimator', 'nn_estimator', 'robust_term',
           'torque_sum', 'torque_saturation', 'ctpd_controller',
           'disturbance')


def catalogue(blocks=None):
    """Markdown catalogue of ``blocks`` (``[(title, block)]``; default every
    bundled block with its defaults).

    Returns
    -------
    str
    """
    items = _bundled() if blocks is None else list(blocks)
    head = ['# Block catalogue', '',
            'Generated from the blocks\' declarations by '
            '`nfblocks.blocks.catalogue.catalogue()`; every block is an '
            '`nfblocks.Block` (see [own_blocks.md](own_blocks.md)). `x[·] '
            '(10)` means the signals `x[0]` ... `x[9]`. Params are given at '
            'run time: `nfb.simulate(loop, T, params={name: value})`.', '']
    return '\n'.join(head + [describe(b, t) for t, b in items]).rstrip() + '\n'
