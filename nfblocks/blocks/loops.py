"""Closed loops: the torque sum, :func:`closed_loop`, and the wiring
helpers :func:`replace_subsystem` and :func:`check_wired_by_name`."""

from __future__ import annotations

import copy

import numpy as np
import control as ct

from ._block import Block, initial_state, param
from ._util import GainConvert, gain_matrix, names, signals
from .error import filtered_error
from .reference import sinusoid_reference
from .saturation import torque_saturation
from .._checks import integer

__all__ = ['torque_sum', 'closed_loop', 'replace_subsystem']


def torque_sum(Kv=20.0, n=2, *, robust=True, name='torque', inputs=None,
               outputs=None):
    """Control-law sum ``tau = fhat + Kv r - v`` (eq. 18).

    Parameters
    ----------
    Kv : float, array_like or (n, n) array, optional
        Outer PD gain, positive definite (default 20, section 6).
    n : int, optional
        Number of joints (default 2).
    robust : bool, optional
        Whether the block has the ``v[i]`` inputs (default True); without
        them ``tau = fhat + Kv r``.
    name : str, optional
        System name (default ``'torque'``).
    inputs, outputs : list of str, optional
        Override the signal names.

    Returns
    -------
    sys : nfblocks.Block
        A static block.

    Notes
    -----
    =======  =========================================  ==========
    kind     names                                      equation
    =======  =========================================  ==========
    inputs   ``fhat[i]``, ``r[i]``, (``v[i]``)          (19), (14)
    outputs  ``tau[i] = fhat + Kv r - v``               (18)
    =======  =========================================  ==========

    Examples
    --------
    >>> import nfblocks as nfb
    >>> s = nfb.torque_sum(Kv=20.0)
    >>> s.output(0, [], [1.0, 2.0, 0.1, 0.0, -3.0, 0.0]).tolist()
    [6.0, 2.0]
    """
    n = integer('n', n, minimum=1)
    K = gain_matrix(Kv, n, 'Kv', positive_definite=True)

    default_in = signals('fhat', n) + signals('r', n) + (
        signals('v', n) if robust else [])
    ft = np.hstack([np.eye(n, dtype=bool), np.ones((n, n), bool)]
                   + ([np.eye(n, dtype=bool)] if robust else []))
    return Block(
        None, _torque_output,
        inputs=names(inputs, default_in, 'input', 'inputs'),
        outputs=names(outputs, signals('tau', n), 'output', 'outputs'),
        params={'Kv': param(K, GainConvert('Kv', n, positive_definite=True),
                            'outer PD gain of eq. (18), (n, n)')},
        constants={'robust': bool(robust)}, feedthrough=ft,
        jacobian=_torque_jacobian, name=name,
        doc={'summary': 'control law tau = fhat + Kv r - v',
             'equations': '(18)'})


def _torque_output(t, x, u, p, y):
    n = y.size
    K = p.Kv
    for i in range(n):
        acc = u[i]
        for j in range(n):
            acc += K[i, j] * u[n + j]
        if p.robust:
            acc -= u[2 * n + i]
        y[i] = acc


def _torque_jacobian(t, x, u, p):
    n = p.Kv.shape[0]
    D = np.hstack([np.eye(n), p.Kv] + ([-np.eye(n)] if p.robust else []))
    return (np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((n, 0)),
            D)


def _joints(plant):
    n = sum(1 for s in plant.output_labels if s.startswith('q['))
    if n == 0:
        raise ValueError(
            f"plant must have outputs named q[i] and dq[i], got "
            f"{plant.output_labels}")
    for base in ('q', 'dq'):
        if any(s not in plant.output_labels for s in signals(base, n)):
            raise ValueError(
                f"plant must have outputs {signals(base, n)}, got "
                f"{plant.output_labels}")
    for base in ('tau', 'tau_d'):
        if any(s not in plant.input_labels for s in signals(base, n)):
            raise ValueError(
                f"plant must have inputs {signals(base, n)}, got "
                f"{plant.input_labels}")
    return n


def _check_block(sys, argname):
    if not isinstance(sys, ct.InputOutputSystem):
        raise TypeError(
            f"{argname} must be a control.InputOutputSystem, got {sys!r}")
    return sys


def closed_loop(plant, controller, reference=None, *, disturbance=None,
                robust=None, Kv=None, Lambda=5.0, error=None,
                saturation=None, name='closed_loop', outputs=None):
    """Wire the paper's loop with :func:`control.interconnect`.

    Two kinds of controller are accepted, told apart by their outputs:

    * an **estimator** with outputs ``fhat[i]`` (the NFN or NN of the
      paper, or a user block with inputs among ``x[k]``, ``r[i]``, ...):
      the loop gets a :func:`~nfblocks.filtered_error` block and the torque
      sum ``tau = fhat + Kv r - v`` (eq. 18);
    * a **controller** with outputs ``tau[i]`` (e.g. the CT-PD baseline):
      it drives the plant directly; the filtered-error block is still added
      so the loop exposes ``e`` and ``r``.

    Parameters
    ----------
    plant : control.InputOutputSystem
        Inputs ``tau[i]``, ``tau_d[i]``; outputs ``q[i]``, ``dq[i]`` (e.g.
        :func:`~nfblocks.arm_plant` or an FMU plant).
    controller : control.InputOutputSystem
        The estimator or controller, see above.
    reference : control.InputOutputSystem, optional
        Outputs ``qd[i]``, ``dqd[i]``, ``ddqd[i]``; default the paper's
        ``[sin t, cos t]`` (for n != 2: ``sin t`` on even, ``cos t`` on odd
        joints).
    disturbance : control.InputOutputSystem, optional
        Outputs ``tau_d[i]``.  Without one, ``tau_d[i]`` become the loop's
        external inputs (zero unless driven).
    robust : control.InputOutputSystem, str or (str, gain), optional
        Robustifying term with outputs ``v[i]`` (estimator loops only);
        none by default (``v = 0``).  A kind (``'linear'``, ``'tanh'``,
        ``'sign'``) or a pair ``(kind, gain)`` builds
        :func:`~nfblocks.robust_term` with the plant's joint count.
    Kv : float, array_like or (n, n) array, optional
        Outer PD gain of the torque sum (default 20; estimator loops only:
        a controller with outputs ``tau`` has its own gains, and passing
        ``Kv`` with one is an error).
    Lambda : float, array_like or (n, n) array, optional
        Filter gain of eq. 14 (default 5), unless ``error`` is given.
    error : control.InputOutputSystem, optional
        A custom filtered-error block.
    saturation : control.InputOutputSystem, float, array_like or model, \
optional
        Actuator saturation between the controller's torque and the plant.
        A block with inputs ``tau_c[i]`` and outputs ``tau[i]`` (e.g.
        :func:`~nfblocks.torque_saturation` with ``smooth=``), or its
        limits: a number, one per joint, or a model with ``effort_limits``
        (a :class:`~nfblocks.SerialArm`), from which the hard clip
        ``torque_saturation(saturation, n=n)`` is built.  The controller's
        (or the torque sum's) output is then called ``tau_c[i]``, the
        commanded torque, and ``tau[i]`` is the torque the plant receives:
        a controller with outputs ``tau[i]`` enters the loop as a copy with
        them renamed (same name, kernels and params).  Default None: no
        saturation.
    name : str, optional
        Name of the loop (default ``'closed_loop'``).
    outputs : list of str, optional
        Signal names to expose (default: ``q``, ``dq``, ``qd``, ``e``, ``r``,
        ``tau``, ``tau_c`` with a saturation, ``tau_d`` when a disturbance
        block is given, ``fhat`` and ``v`` when present, each for all
        joints).

    Returns
    -------
    sys : control.InterconnectedSystem
        With ``sys.x0``, the initial state gathered from the blocks'
        declared ``x0`` (zero for blocks that are not
        :class:`~nfblocks.Block`).

    Examples
    --------
    >>> import nfblocks as nfb
    >>> arm = nfb.TwoLinkArm()
    >>> loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    >>> loop.nstates, loop.input_labels
    (4, ['tau_d[0]', 'tau_d[1]'])

    The same loop with the torque the plant receives clipped to 30 N m:

    >>> sat = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
    ...                       saturation=30.0)
    >>> [s for s in sat.output_labels if s.startswith('tau')]
    ['tau[0]', 'tau[1]', 'tau_c[0]', 'tau_c[1]']
    """
    _check_block(plant, 'plant')
    _check_block(controller, 'controller')
    n = _joints(plant)
    outs = controller.output_labels
    if all(s in outs for s in signals('fhat', n)):
        estimator = True
    elif all(s in outs for s in signals('tau', n)) or (
            saturation is not None
            and all(s in outs for s in signals('tau_c', n))):
        estimator = False
    else:
        raise ValueError(
            f"controller must output fhat[0..{n - 1}] (an estimator) or "
            f"tau[0..{n - 1}] (a controller), got outputs {outs}")
    if saturation is not None:
        saturation = _saturation(saturation, n)
        if not estimator:
            controller = _commanding(controller, n)
    if reference is None:
        reference = sinusoid_reference(n=n)
    _check_block(reference, 'reference')
    if error is None:
        error = filtered_error(Lambda, n)
    _check_block(error, 'error')
    if isinstance(robust, str) or (isinstance(robust, tuple)
                                   and len(robust) == 2):
        from .robust import robust_term
        kind, gain = (robust, 300.0) if isinstance(robust, str) else robust
        robust = robust_term(kind, gain, n)
    for arg, blk, base in (('reference', reference, 'qd'),
                           ('robust', robust, 'v'),
                           ('disturbance', disturbance, 'tau_d'),
                           ('saturation', saturation, 'tau'),
                           ('controller', controller,
                            'fhat' if estimator else
                            'tau' if saturation is None else 'tau_c')):
        if blk is None:
            continue
        _check_block(blk, arg)
        m = sum(1 for s in blk.output_labels if s.startswith(base + '['))
        if m and m != n:
            raise ValueError(
                f"{arg} has {m} joints (outputs {base}[0..{m - 1}]) but the "
                f"plant has {n}: build it with n={n}")
    if Kv is not None and not estimator:
        raise ValueError(
            f"Kv={Kv!r} is the gain of the torque sum of estimator loops; "
            f"the controller {controller.name!r} outputs tau itself (give "
            f"it its gains, e.g. ctpd_controller(..., Kv=...))")
    if robust is not None and not estimator:
        raise ValueError(
            "robust is only used with an estimator (a controller with "
            "outputs tau drives the plant directly)")
    syslist = [plant, reference, error, controller]
    if estimator:
        syslist.append(torque_sum(
            20.0 if Kv is None else Kv, n, robust=robust is not None,
            outputs=None if saturation is None else signals('tau_c', n)))
    if saturation is not None:
        syslist.append(saturation)
    if robust is not None:
        syslist.append(_check_block(robust, 'robust'))
    if disturbance is not None:
        syslist.append(_check_block(disturbance, 'disturbance'))
    sysnames = [s.name for s in syslist]
    dup = {s for s in sysnames if sysnames.count(s) > 1}
    if dup:
        raise ValueError(
            f"the blocks must have distinct names; {sorted(dup)} appear more "
            f"than once (pass name=... to the factories)")

    if outputs is None:
        bases = ['q', 'dq', 'qd', 'e', 'r', 'tau']
        if saturation is not None:
            bases.append('tau_c')
        if disturbance is not None:
            bases.append('tau_d')
        if estimator:
            bases.append('fhat')
        if robust is not None:
            bases.append('v')
        outputs = [s for b in bases for s in signals(b, n)]
    outputs = list(outputs)
    available = {s for sys in syslist for s in sys.output_labels}
    missing = [s for s in outputs if s not in available]
    if missing:
        raise ValueError(
            f"outputs {missing} are not outputs of any block; available: "
            f"{sorted(available)}")

    inplist = [] if disturbance is not None else \
        [f'{plant.name}.{s}' for s in signals('tau_d', n)]
    loop = ct.interconnect(
        syslist, inplist=inplist, outlist=outputs,
        inputs=signals('tau_d', n) if inplist else None, outputs=outputs,
        name=name, check_unused=False)
    unused_in, _ = loop.unused_signals()
    if unused_in:
        raise ValueError(
            "some block inputs are not connected to any signal: "
            + ', '.join(f'{syslist[i].name}.{syslist[i].input_labels[j]}'
                        for i, j in sorted(unused_in)))
    loop.x0 = initial_state(loop)
    return loop


def replace_subsystem(loop, block, name=None):
    """The interconnected ``loop`` with its subsystem ``name`` replaced by ``block``.

    The blocks are rewired by signal name (the nfblocks convention), keeping
    the loop's external inputs, outputs and name, so that e.g. a scenario's
    Python plant can be swapped for :func:`nfblocks.fmu_plant`::

        loop = replace_subsystem(scenario.system, fmu_plant(bundled_arm_fmu()))

    Parameters
    ----------
    loop : control.InterconnectedSystem
    block : control.InputOutputSystem
    name : str, optional
        The subsystem to replace (default ``block.name``).

    Returns
    -------
    control.InterconnectedSystem
        With ``x0`` gathered from the blocks' declared ``x0`` (zero for
        blocks that are not :class:`nfblocks.Block`), as
        :func:`nfblocks.closed_loop` does.
    """
    if not isinstance(loop, ct.InterconnectedSystem):
        raise TypeError(f"loop must be a control.InterconnectedSystem, got {type(loop).__name__}")
    if not isinstance(block, ct.InputOutputSystem):
        raise TypeError(f"block must be a control.InputOutputSystem, got {type(block).__name__}")
    name = block.name if name is None else name
    names = [s.name for s in loop.syslist]
    if name not in names:
        raise ValueError(f"loop has no subsystem named {name!r}; its subsystems are {names}")
    check_wired_by_name(loop)
    syslist = [block if s.name == name else s for s in loop.syslist]
    new = ct.interconnect(syslist, inputs=list(loop.input_labels),
                          outputs=list(loop.output_labels), name=loop.name, check_unused=False)
    new.x0 = initial_state(new)
    return new


def _saturation(saturation, n):
    """The saturation block of :func:`closed_loop`: given, or built from
    limits; checked for ``tau_c[i]`` in and ``tau[i]`` out."""
    if not isinstance(saturation, ct.InputOutputSystem):
        try:
            saturation = torque_saturation(saturation, n=n)
        except (TypeError, ValueError) as exc:
            raise type(exc)(f"saturation: {exc}") from None
    ins, outs = saturation.input_labels, saturation.output_labels
    if any(s not in ins for s in signals('tau_c', n)) or any(
            s not in outs for s in signals('tau', n)):
        raise ValueError(
            f"saturation must have inputs {signals('tau_c', n)} and outputs "
            f"{signals('tau', n)} (the plant has {n} joints), got inputs "
            f"{ins} and outputs {outs}")
    return saturation


def _commanding(controller, n):
    """``controller`` with its outputs ``tau[i]`` renamed ``tau_c[i]`` (a
    shallow copy of the same name; the original is left as it was), or
    itself when it outputs ``tau_c[i]`` already."""
    outs = list(controller.output_labels)
    tau, tau_c = signals('tau', n), signals('tau_c', n)
    if all(s in outs for s in tau_c):
        return controller
    if any(s in outs for s in tau_c):
        raise ValueError(
            f"controller {controller.name!r} outputs both tau and some of "
            f"tau_c; with a saturation it must output tau[i] (renamed "
            f"tau_c[i] in the loop) or tau_c[i], got {outs}")
    new = copy.copy(controller)
    new.set_outputs([('tau_c' + s[3:]) if s in tau else s for s in outs])
    return new


def check_wired_by_name(loop):
    """Raise ValueError unless ``loop``'s internal wiring is exactly the one
    that connecting its blocks by signal name gives.

    :func:`nfblocks.cosimulate` and :func:`nfblocks.replace_subsystem`
    rebuild a loop from its top-level blocks by signal name; a loop with explicit connections that differ
    (a gain such as ``-1``, a signal connected under another name, an input
    left unconnected although an output of that name exists, or only some
    of several same-named outputs summed) would silently become another
    system, so it is refused.
    """
    in_names = [(s.name, sig) for s in loop.syslist for sig in s.input_labels]
    out_names = [(s.name, sig) for s in loop.syslist for sig in s.output_labels]
    C = np.asarray(loop.connect_map)
    bad = []
    for i, (blk, sig) in enumerate(in_names):
        by_name = {j for j, (_, o) in enumerate(out_names) if o == sig}
        wired = set(np.flatnonzero(C[i]).tolist())
        if wired != by_name or any(C[i, j] != 1 for j in wired):
            srcs = ', '.join(f'{C[i, j]:g} * {out_names[j][0]}.{out_names[j][1]}'
                             for j in sorted(wired)) or 'nothing'
            bad.append(f'{blk}.{sig} <- {srcs}')
    if bad:
        raise ValueError(
            "the loop is not wired by signal name (the blocks can only be "
            "rewired by name, which would change it): " + '; '.join(bad[:5])
            + (' ...' if len(bad) > 5 else ''))
