"""
Frozen-time poles of the paper's loops along scenario 1, and eq. (25)
=====================================================================

The NFN loop of scenario 1 (104 states: the arm and the 100 NFN weights)
and the CT-PD loop (exact model, Kp = 100, Kv = 20) are simulated over the
horizon (the paper's 30 s by default), linearized at ``--points`` points of
the run with :func:`nfblocks.linearize_along` (analytic Jacobians,
assembled from the blocks'), and their frozen-time poles plotted against
time.  For contrast, the CT-PD loop of scenario 3 (its nominal model is
wrong after the load drops at 5 s) is linearized too.  The Lyapunov
monitor (:func:`nfblocks.lyapunov_monitor`) then shows V(t) of eq. (25)
and ||r(t)|| against the ultimate bound of Theorem 2, with W* the
least-squares fit of the robot function f(x) on the run's regressor.

It prints, for each loop, its state count, the linearization's method and
time, and the largest real part of the frozen poles (overall and after
t = 1 s); then the monitor's mu_N, bound and how long ||r|| stays above it.
It writes ``frozen_poles_nfn.png``, ``frozen_poles_ctpd.png``,
``frozen_poles_ctpd_scenario3.png`` and ``lyapunov_scenario1.png`` into
the output folder::

    python examples/linearize_scenario1.py [--out DIR] [--horizon 30]
                                           [--points 200] [--backend auto]

``--out`` defaults to the current folder (the figures of
docs/linearization.md are made with ``--out docs/img``); ``--backend`` is passed to
:func:`nfblocks.simulate`.
"""

import argparse
import os
import time

import matplotlib
matplotlib.use('Agg')
import numpy as np                                      # noqa: E402

import nfblocks as nfb                                  # noqa: E402
import nfblocks.paper.scenarios as sc                         # noqa: E402
from nfblocks.analysis import (linearize_along, lyapunov_monitor,  # noqa
                               plot_frozen_poles, plot_lyapunov)

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().partition('\n')[0])
    ap.add_argument('--out', default='.',
                    help='folder for the figures (default: the current one)')
    ap.add_argument('--horizon', type=float, default=30.0,
                    help='horizon (s), default 30')
    ap.add_argument('--points', type=int, default=200,
                    help='linearization points per run, default 200')
    ap.add_argument('--backend', default='auto',
                    help="nfblocks.simulate's backend (default auto)")
    args = ap.parse_args(argv)
    if not args.horizon > 0.0:
        ap.error(f'--horizon must be positive, got {args.horizon:g}')
    if args.points < 2:
        ap.error(f'--points must be at least 2, got {args.points}')
    os.makedirs(args.out, exist_ok=True)

    nfn = sc.build(1, 'nfn', T=args.horizon)
    arm = nfb.TwoLinkArm()
    ctpd = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
                           name='ctpd_loop')
    # the CT-PD of scenario 3 (nominal model, the load drops at 5 s) for
    # contrast: its frozen poles leave -10 when the model is wrong
    drop = sc.build(3, 'ctpd', T=args.horizon)
    be = args.backend
    runs = {'nfn': (nfn.system, nfn.simulate(backend=be)),
            'ctpd': (ctpd, nfb.simulate(ctpd, nfn.timepts, backend=be)),
            'ctpd_scenario3': (drop.system, drop.simulate(backend=be))}

    for key, (loop, resp) in runs.items():
        idx = np.linspace(0, resp.time.size - 1, args.points).round()
        times = resp.time[idx.astype(int)]
        t0 = time.perf_counter()
        lin = linearize_along(loop, resp, times)
        wall = time.perf_counter() - t0
        p = lin.poles()
        moving = np.abs(p) > 1e-9 * np.maximum(
            1, np.abs(lin.A).max(axis=(1, 2)))[:, None]
        absc = np.where(moving, p.real, -np.inf).max(axis=1)
        print(f"{loop.name}: {loop.nstates} states, {len(lin)} points in "
              f"{wall:.2f} s ({lin.method}); non-zero poles per point "
              f"{int(moving.sum(axis=1).mean())}; largest real part "
              f"{absc.max():+.3g} (t = {lin.times[absc.argmax()]:.2f} s), "
              f"after t = 1 s "
              f"{absc[lin.times >= 1].max(initial=-np.inf):+.3g}; points "
              f"with a right-half-plane frozen pole: "
              f"{int((absc > 0).sum())}")
        late = lin.times >= 6.0
        if key != 'nfn' and late.any():
            print(f"  frozen poles for t >= 6 s: real parts "
                  f"{p.real[late].min():.3f} .. {p.real[late].max():.3f}")
        if key == 'ctpd':
            print(f"  CT-PD frozen poles (all points): "
                  f"{np.unique(p.real.round(4))} +/- "
                  f"{np.abs(p.imag).max():.1e} j -- the roots of "
                  f"s^2 + 20 s + 100, twice")
        which = 'scenario 3 (m2: 1 -> 0.8 kg at 5 s)' \
            if key == 'ctpd_scenario3' else 'scenario 1'
        fig = plot_frozen_poles(
            lin, title=f'Frozen-time poles along {which}: {loop.name} '
                       f'({loop.nstates} states)')
        path = os.path.join(args.out, f'frozen_poles_{key}.png')
        fig.savefig(path, dpi=110)
        print(f"  wrote {os.path.relpath(path)}")

    loop, resp = runs['nfn']
    mon = lyapunov_monitor(loop, resp)
    late = mon.time >= 5.0
    print(f"Lyapunov monitor ({loop.name}): W* by least squares of f(x) on "
          f"the NFN regressor, mu_N = {mon.mu_N:.3g} N m (max residual on "
          f"the run), tau_B = {mon.tau_B:g}, lambda_min(Kv) = "
          f"{mon.lambda_min_Kv:g} -> bound ||r|| <= {mon.bound:.3g}; "
          f"||r|| above it {100 * mon.time_above_bound():.2f} % of the time "
          f"(last at t = "
          f"{mon.time[mon.r_norm > mon.bound].max(initial=0.0):.2f} s); "
          f"max ||r|| for t >= 5 s "
          f"{mon.r_norm[late].max(initial=0.0):.3g}; V from "
          f"{mon.V[0]:.4g} to {mon.V[-1]:.4g} J (weight term "
          f"{mon.V_w[0]:.4g} -> {mon.V_w[-1]:.4g})")
    fig = plot_lyapunov(mon, title='Lyapunov function (25) along scenario 1, '
                                   'NFN loop')
    path = os.path.join(args.out, 'lyapunov_scenario1.png')
    fig.savefig(path, dpi=110)
    print(f"  wrote {os.path.relpath(path)}")


if __name__ == '__main__':
    main()
