"""The rest of the loop of a co-simulation (not public API): the
python-control blocks that are not FMUs.

* :func:`rest_of_loop` -- the blocks taken out of the closed loop (or given
  as they are), checked and interconnected by signal name into one system;
* :func:`evaluators` -- its right-hand side and output functions;
* :func:`rest_method` and :func:`integrate` -- the integrator that advances
  it between two communication points: the engine's fixed-step methods
  (:data:`nfblocks.engine.fixed_step.SOLVERS`) or an adaptive
  :func:`scipy.integrate.solve_ivp` method (:data:`ADAPTIVE`).
"""

from __future__ import annotations

import control as ct

from ..engine import fixed_step as _fixed_step
from ..blocks.loops import check_wired_by_name

__all__ = ['rest_of_loop', 'evaluators', 'rest_method', 'integrate', 'ADAPTIVE']

#: The adaptive methods of :func:`scipy.integrate.solve_ivp` for the rest of
#: the loop (restarted at every communication point).
ADAPTIVE = ('RK23', 'RK45', 'DOP853', 'Radau', 'BDF', 'LSODA')


def _blocks_of(system, replaced):
    """The python-control blocks of the rest of the loop, and the full loop (or None)."""
    if isinstance(system, ct.InterconnectedSystem) and \
            any(s.name in replaced for s in system.syslist):
        check_wired_by_name(system)
        return [s for s in system.syslist if s.name not in replaced], system
    if isinstance(system, ct.NonlinearIOSystem):
        return [system], None
    if isinstance(system, (list, tuple)) and all(isinstance(s, ct.InputOutputSystem)
                                                 for s in system):
        return list(system), None
    raise TypeError(
        "cosimulate: system must be the closed loop (an interconnected system with a "
        f"subsystem named {sorted(replaced)}), a python-control system or a list of them; "
        f"got {type(system).__name__}")


def rest_of_loop(system, replaced, fmu_outputs):
    """The rest of the loop as one interconnected system.

    Parameters
    ----------
    system : InterconnectedSystem, NonlinearIOSystem or list of them
        As for :func:`cosimulate`.
    replaced : set of str
        The names of the FMUs (the subsystems of ``system`` they replace).
    fmu_outputs : list of str
        The (mapped) outputs of the FMUs.

    Returns
    -------
    rest : control.InterconnectedSystem
        The blocks wired by signal name, named ``'rest'``.
    loop : control.InterconnectedSystem or None
        ``system`` when the FMUs replace some of its subsystems.
    inputs : list of str
        The inputs of ``rest`` (FMU outputs).
    outputs : list of str
        The outputs of ``rest`` (every output of its blocks).

    Raises
    ------
    TypeError
        ``system`` is none of the accepted kinds.
    ValueError
        A block declares events, or an input of the rest is neither an
        output of a block nor of an FMU.
    """
    blocks, loop = _blocks_of(system, replaced)
    from ..engine.graph import flatten
    from ..engine.hybrid import events_of
    evented = [name for b in blocks for blk, name in flatten(b).leaves
               if events_of(blk) is not None]
    if evented:
        raise ValueError(
            f"cosimulate: the blocks {evented} of the rest of the loop declare events "
            f"(nfblocks.Events), which the co-simulation master does not locate; run "
            f"the loop with nfblocks.simulate instead, the FMU as a Model Exchange "
            f"block (nfblocks.fmu_plant)")
    fmu_out = list(fmu_outputs)
    produced = [s for b in blocks for s in b.output_labels]
    ext = []
    for b in blocks:
        for s in b.input_labels:
            if s not in produced and s not in ext:
                ext.append(s)
    missing = [s for s in ext if s not in fmu_out]
    if missing:
        raise ValueError(
            f"cosimulate: the inputs {missing} of the rest of the loop are neither an "
            f"output of another block nor of the FMU(s) (FMU outputs: {fmu_out}); "
            "adjust the mapping")
    outs = list(dict.fromkeys(produced))
    rest = ct.interconnect(blocks, inputs=ext, outputs=outs, name='rest',
                           check_unused=False)
    return rest, loop, ext, outs


def evaluators(rest):
    """(rhs, out) of the rest of the loop: nfblocks' scheduled evaluator when it
    applies, else python-control's own."""
    try:
        from ..engine.scheduled import compile_interconnect
        fs = compile_interconnect(rest, warn=False)
    except Exception:   # pragma: no cover - fall back to python-control
        fs = None
    if fs is not None:
        return fs.rhs, fs.out
    rest._update_params(None)
    return rest._rhs, rest._out


def rest_method(method):
    """The integrator name ``method`` stands for: a fixed-step method of
    :data:`nfblocks.engine.fixed_step.SOLVERS` (in any letter case, e.g.
    ``'rk4'``) or one of :data:`ADAPTIVE`.

    Raises
    ------
    TypeError
        ``method`` is not a str.
    ValueError
        It names neither.
    """
    if not isinstance(method, str):
        raise TypeError(f"cosimulate: method must be a str, got {method!r}")
    fixed = {name.upper(): name for name in _fixed_step.SOLVERS}
    if method.upper() in fixed:
        return fixed[method.upper()]
    if method not in ADAPTIVE:
        others = [name for name in _fixed_step.SOLVERS if name != 'RK4']
        raise ValueError(f"cosimulate: method must be 'RK4' or another fixed-step method "
                         f"{others}, or a solve_ivp method {list(ADAPTIVE)}, got {method!r}")
    return method


def integrate(method, fun, t0, x0, t1, substeps=1, solve_ivp_kwargs=None):
    """The state of the rest of the loop at ``t1`` from ``x0`` at ``t0``.

    Parameters
    ----------
    method : str
        A name :func:`rest_method` returns: a fixed-step method takes
        ``substeps`` equal steps (:func:`nfblocks.engine.fixed_step.integrate`),
        an adaptive one runs :func:`scipy.integrate.solve_ivp` over
        ``[t0, t1]`` with ``solve_ivp_kwargs``.
    fun : callable
        ``fun(t, x)``, the right-hand side (the inputs already filled in).
    t0, t1 : float
    x0 : ndarray
    substeps : int, optional
        Fixed-step methods only.
    solve_ivp_kwargs : dict, optional
        Adaptive methods only.

    Returns
    -------
    ndarray

    Raises
    ------
    RuntimeError
        ``solve_ivp`` failed.
    """
    if method in _fixed_step.SOLVERS:
        return _fixed_step.integrate(method, fun, t0, x0, t1, substeps)
    from scipy.integrate import solve_ivp
    sol = solve_ivp(fun, (t0, t1), x0, method=method, **(solve_ivp_kwargs or {}))
    if not sol.success:
        raise RuntimeError(f"cosimulate: integrating the rest of the loop failed "
                           f"at t = {t0:g}: {sol.message}")
    return sol.y[:, -1].copy()
