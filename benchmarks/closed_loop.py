"""Closed-loop simulation speed: scenario 1 of the paper with the NFN.

One run of each path, all in this process, same solver and tolerances:

  (a)  control.input_output_response on the block diagram
  (b)  nfblocks.simulate, backend='scheduled'
  (c)  nfblocks.simulate, backend='compiled' (numba + CyRK; its compilation
       or load from the disk cache is not timed)
  (d)  a hand-written single numpy function (benchmarks/baseline_nfn.py)
       with scipy.integrate.solve_ivp

and prints wall time, right-hand-side evaluations, microseconds per
evaluation (wall / evaluations, so the solver's own work is included), the
cost of the bare right-hand side alone, and the ratios (a)/(b) (target
>= 5), (b)/(d) (target <= 1.2), (c)/(d) (target <= 0.1) and (c)/(b)
(target <= 1/20).  Every path's states are compared with (a).

    python benchmarks/closed_loop.py              # 30 s, RK45 1e-7/1e-9
    python benchmarks/closed_loop.py --horizon 5  # quicker
"""

import argparse
import copy
import os
import sys
import time

import numpy as np
import scipy.integrate

import control as ct

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import nfblocks as nfb                                      # noqa: E402
import nfblocks.paper.scenarios as sc                             # noqa: E402
from nfblocks.engine import scheduled as fastsim              # noqa: E402
from baseline_nfn import (make_rhs, make_rhs_tuned,          # noqa: E402
                          settings_from_loop)


def _counted(fun):
    count = [0]

    def wrapped(t, x):
        count[0] += 1
        return fun(t, x)
    return wrapped, count


def _best(fun, repeat):
    """Run ``fun()`` `repeat` times; (smallest wall time, last result)."""
    best, res = None, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        res = fun()
        wall = time.perf_counter() - t0
        best = wall if best is None else min(best, wall)
    return best, res


def _rhs_us(fun, T, states, n=200, repeat=9):
    """Microseconds per call of the bare rhs ``fun(t, x)`` at `n` states of
    the trajectory (best of `repeat`)."""
    idx = np.linspace(0, len(T) - 1, n).astype(int)
    pts = [(float(T[k]), np.ascontiguousarray(states[:, k])) for k in idx]
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        for t, x in pts:
            fun(t, x)
        wall = (time.perf_counter() - t0) / len(pts)
        best = wall if best is None else min(best, wall)
    return 1e6 * best


def run(horizon=30.0, rtol=1e-7, atol=1e-9, method='RK45', skip=(),
        repeat=5):
    scen = sc.build(1, 'nfn', T=horizon)
    loop, T, X0, U = scen.system, scen.timepts, scen.X0, scen.U
    ivp = dict(rtol=rtol, atol=atol)
    u0 = np.zeros(loop.ninputs) + U
    rows, ref = [], None

    def record(label, key, wall, nfev, states, rhs_us=None):
        err = None
        if ref is not None and states is not None:
            err = float(np.max(np.abs(states - ref))
                        / max(1.0, np.max(np.abs(ref))))
        rows.append(dict(label=label, key=key, wall=wall, nfev=nfev,
                         err=err, rhs_us=rhs_us))

    # (a) python-control (run once: it is the slow one)
    if 'a' not in skip:
        count = [0]
        rhs = loop._rhs

        def counted(t, x, u):
            count[0] += 1
            return rhs(t, x, u)
        proxy = copy.copy(loop)
        proxy._rhs = counted
        wall, resp = _best(lambda: ct.input_output_response(
            proxy, T, U, X0, solve_ivp_method=method,
            solve_ivp_kwargs=ivp, return_x=True), 1)
        ref = resp.states
        loop._update_params(None)
        record('(a) control.input_output_response', 'a', wall, count[0],
               None, _rhs_us(lambda t, x: loop._rhs(t, x, u0), T, ref,
                             n=50, repeat=3))

    # (b) nfblocks.simulate, scheduled backend; (c) compiled backend (its
    # compilation, or the load from the disk cache, is not timed)
    fast = fastsim.compile_interconnect(loop)
    for key, backend in (('b', 'scheduled'), ('c', 'compiled')):
        t0 = time.perf_counter()
        nfb.simulate(loop, T[:3], U, X0, backend=backend)     # warm up
        warm = time.perf_counter() - t0
        wall, resp = _best(lambda: nfb.simulate(
            loop, T, U, X0, backend=backend, solve_ivp_method=method,
            rtol=rtol, atol=atol), repeat)
        if ref is None:
            ref = resp.states
        if key == 'b':
            rhs_us = _rhs_us(lambda t, x: fast.fast_rhs(t, x, u0), T, ref)
            label = '(b) nfblocks.simulate [scheduled]'
        else:
            from nfblocks.engine.compiled import CompiledBackend
            be = CompiledBackend(loop)
            be.prepare(None, T[[0, -1]], np.repeat(u0[:, None], 2, axis=1))
            rhs_us = _rhs_us(lambda t, x: be.rhs(t, x, u0), T, ref)
            label = (f'(c) nfblocks.simulate [compiled; first run '
                     f'{warm:.1f} s untimed]')
        record(label, key, wall, resp.nfev, resp.states, rhs_us)

    # (d) hand-written numpy rhs, solve_ivp
    settings = settings_from_loop(loop)
    for label, key, maker in (('(d) hand-written numpy + solve_ivp', 'd',
                               make_rhs),
                              ("(d') hand-tuned numpy + solve_ivp", "d'",
                               make_rhs_tuned)):
        rhs = maker(**settings)
        fun, count = _counted(rhs)

        def solve():
            count[0] = 0
            return scipy.integrate.solve_ivp(
                fun, (T[0], T[-1]), X0, t_eval=T, method=method, **ivp)
        wall, sol = _best(solve, repeat)
        record(label, key, wall, count[0], sol.y, _rhs_us(rhs, T, ref))
    return rows


def table(rows, horizon, rtol, atol, method):
    by = {r['key']: r for r in rows}
    lines = [f"Scenario 1, NFN, {horizon:g} s, {method} rtol={rtol:g} "
             f"atol={atol:g}, python-control {ct.__version__}",
             f"{'path':58s} {'wall s':>7s} {'rhs evals':>9s} "
             f"{'us/eval':>7s} {'rhs us':>7s} {'vs (d)':>6s} {'(a)/x':>6s} "
             f"{'states vs (a)':>13s}",
             "(us/eval = wall / evaluations, solver included; rhs us = the "
             "bare rhs function, timed alone at 200 states of the run)"]
    d = by.get('d')
    a = by.get('a')
    for r in rows:
        if r['wall'] is None:
            lines.append(f"{r['label']:58s} {'-':>7s}")
            continue
        us = 1e6 * r['wall'] / r['nfev'] if r['nfev'] else float('nan')
        vs_d = r['wall'] / d['wall'] if d else float('nan')
        a_over = a['wall'] / r['wall'] if a else float('nan')
        err = '' if r['err'] is None else f"{r['err']:.1e}"
        rus = '' if r['rhs_us'] is None else f"{r['rhs_us']:.1f}"
        lines.append(f"{r['label']:58s} {r['wall']:7.3f} {r['nfev']:9d} "
                     f"{us:7.1f} {rus:>7s} {vs_d:6.2f} {a_over:6.2f} "
                     f"{err:>13s}")
    lines.append('')

    def ratio(x, y):
        if x in by and y in by and by[x]['wall'] and by[y]['wall']:
            return by[x]['wall'] / by[y]['wall']
        return None
    for x, y, target, ok in (('a', 'b', '>= 5', lambda v: v >= 5),
                             ('b', 'd', '<= 1.2', lambda v: v <= 1.2),
                             ('c', 'd', '<= 0.1', lambda v: v <= 0.1),
                             ('c', 'b', '<= 1/20', lambda v: v <= 0.05),
                             ('b', "d'", '(tuned baseline)', None),
                             ('c', "d'", '(tuned baseline)', None)):
        v = ratio(x, y)
        if v is None:
            continue
        verdict = '' if ok is None else ('met' if ok(v) else 'NOT met')
        rx, ry = by[x].get('rhs_us'), by[y].get('rhs_us')
        rr = f"   (bare rhs: {rx / ry:6.2f})" if rx and ry else ''
        lines.append(f"({x})/({y}) wall = {v:6.2f}   target {target:16s} "
                     f"{verdict:8s}{rr}")
    return '\n'.join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--horizon', type=float, default=30.0)
    ap.add_argument('--rtol', type=float, default=1e-7)
    ap.add_argument('--atol', type=float, default=1e-9)
    ap.add_argument('--method', default='RK45')
    ap.add_argument('--repeat', type=int, default=5,
                    help='runs of each fast path; the best is shown '
                    '(python-control runs once)')
    ap.add_argument('--skip-ct', action='store_true',
                    help='skip (a), the slow python-control run')
    args = ap.parse_args(argv)
    rows = run(args.horizon, args.rtol, args.atol, args.method,
               skip=('a',) if args.skip_ct else (), repeat=args.repeat)
    print(table(rows, args.horizon, args.rtol, args.atol, args.method))


if __name__ == '__main__':
    main()
