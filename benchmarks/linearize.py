"""Linearization along a trajectory: nfblocks.analysis vs control.linearize.

The paper's scenario-1 NFN loop (104 states) is simulated over 30 s and
linearized at 200 points of the run (every 15th point of the 0.01 s output
grid), in this one process:

  (a) nfblocks.analysis.linearize_along   analytic, assembled from the
                                           blocks' Jacobians
  (b) control.linearize at each point     one-sided differences, eps 1e-6
  (c) linearize_along(method='numerical') central differences of the whole
                                           loop (only with --numerical)

and prints wall time, milliseconds per point, the ratio to (a), and the
largest difference of A from (a) relative to max|A| (the finite-difference
error of (b) and (c)).  Target: (a) under 2 s.

    python benchmarks/linearize.py [--points 200] [--horizon 30] [--numerical]
"""

import argparse
import time

import numpy as np
import control as ct

import nfblocks.paper.scenarios as sc
from nfblocks.analysis import linearize_along


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--points', type=int, default=200)
    ap.add_argument('--horizon', type=float, default=30.0)
    ap.add_argument('--numerical', action='store_true',
                    help='also time whole-loop central differences')
    args = ap.parse_args(argv)

    scen = sc.build(1, 'nfn', T=args.horizon)
    loop = scen.system
    t0 = time.perf_counter()
    resp = scen.simulate()
    t_sim = time.perf_counter() - t0
    idx = np.linspace(0, resp.time.size - 1, args.points).round().astype(int)
    times = resp.time[idx]
    print(f"{loop.name}: {loop.nstates} states, {loop.ninputs} inputs, "
          f"{loop.noutputs} outputs; simulated {args.horizon:g} s in "
          f"{t_sim:.1f} s; {times.size} points, t = {times[0]:g} .. "
          f"{times[-1]:g} s")

    rows = []
    t0 = time.perf_counter()
    lin = linearize_along(loop, resp, times)
    wall = time.perf_counter() - t0
    rows.append(('nfblocks linearize_along (analytic)', wall, None))
    ref_A = lin.A

    t0 = time.perf_counter()
    A_ct = np.empty_like(ref_A)
    for k in range(times.size):
        ss = ct.linearize(loop, lin.states[k], lin.inputs[k], t=times[k])
        A_ct[k] = ss.A
    wall = time.perf_counter() - t0
    rows.append(('control.linearize (one-sided, 1e-6)', wall, A_ct))

    if args.numerical:
        t0 = time.perf_counter()
        num = linearize_along(loop, resp, times, method='numerical')
        wall = time.perf_counter() - t0
        rows.append(("linearize_along(method='numerical')", wall, num.A))

    base = rows[0][1]
    scale = np.abs(ref_A).max(axis=(1, 2))
    print(f"\n{'method':<38} {'wall (s)':>9} {'ms/point':>9} "
          f"{'ratio':>8} {'max |dA|/max|A|':>16}")
    for label, wall, A in rows:
        dev = '-' if A is None else \
            f"{(np.abs(A - ref_A).max(axis=(1, 2)) / scale).max():.2e}"
        print(f"{label:<38} {wall:9.3f} {1e3 * wall / times.size:9.2f} "
              f"{wall / base:8.1f} {dev:>16}")
    print(f"\nlinearize_along: {lin.method}, blocks "
          f"{lin.block_methods}; target < 2 s: "
          f"{'met' if base < 2.0 else 'NOT met'}")


if __name__ == '__main__':
    main()
