"""The backends of nfblocks.simulate against each other, in one process.

    python benchmarks/backends.py            # everything (several minutes)
    python benchmarks/backends.py --quick    # shorter horizons, fewer runs

Prints one table per measurement, each as a ratio against a baseline run in
the same process:

1. compiled vs scheduled on scenario 1 (NFN, 30 s) and on the three-link
   NFN loop (30 s), compilation excluded (a warm-up run first);
2. the first compiled run in a fresh process with a warm disk cache vs the
   second run in that process (the cost of loading the cached code);
3. a 64-setting Kv sweep of scenario 1 on one compiled loop vs the same
   sweep on the scheduled backend;
4. stiff loops: Radau with the loop Jacobian assembled from the blocks'
   Jacobians vs RK45, and the difference of their final states: the
   scenario-1 NFN with Lambda = 1e4, Kv = 1e5 (over 0.01 s: RK45 needs
   about 3.3 million evaluations per second of it, and Radau is slower
   still, see benchmarks/README.md) and the CT-PD loop with Kp = 1e8,
   Kv = 2e4 (1 s).
   The table also gives each loop's most oscillatory Jacobian eigenvalue
   along the run and its damping ratio, which say why: the NFN loop's
   fast modes are lightly damped oscillations (about 2e5 rad/s, damping
   0.015), which every accurate method must resolve, where the CT-PD
   loop's are real and strongly damped, which Radau steps over.

`nfblocks paper` end to end is timed from the shell (see
benchmarks/README.md): ``nfblocks paper --backend scheduled`` vs the
default.
"""

import argparse
import os
import subprocess
import sys
import textwrap
import time

import numpy as np

import nfblocks as nfb
import nfblocks.paper.scenarios as sc
from nfblocks.engine.jacobian import LoopJacobian


def _three_link(T):
    arm = nfb.ThreeLinkArm()
    centres = [[-40, -10, 20, 60, 100]] * 3
    return nfb.closed_loop(nfb.arm_plant(arm),
                           nfb.nfn_estimator(centres, 1.5, modification=None),
                           name='three_link')


def _best(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def table(title, rows, header):
    print(f'\n{title}')
    widths = [max(len(str(r[i])) for r in rows + [header])
              for i in range(len(header))]
    print('  '.join(str(h).ljust(w) for h, w in zip(header, widths)))
    for r in rows:
        print('  '.join(str(c).ljust(w) for c, w in zip(r, widths)))


def bench_backends(T, repeat):
    rows = []
    for name, loop in (('scenario 1 NFN', sc.build(1, 'nfn', T=T).system),
                       ('three-link NFN', _three_link(T))):
        nfb.simulate(loop, 0.05, backend='compiled')        # compile
        nfb.simulate(loop, 0.05, backend='scheduled')
        tc, rc = _best(lambda: nfb.simulate(loop, T, backend='compiled'),
                       repeat)
        ts, rs = _best(lambda: nfb.simulate(loop, T, backend='scheduled'),
                       max(1, repeat // 2))
        diff = np.abs(rc.states - rs.states).max() / max(
            np.abs(rs.states).max(), 1.0)
        rows.append((name, f'{ts:.3f}', f'{tc:.4f}', rs.nfev,
                     f'{ts / rs.nfev * 1e6:.1f}', f'{tc / rc.nfev * 1e6:.2f}',
                     f'1/{ts / tc:.0f}', 'met' if tc <= ts / 20 else
                     'NOT met', f'{diff:.1e}'))
    table(f'1. compiled vs scheduled, {T:g} s, RK45 rtol 1e-7 atol 1e-9 '
          f'(best of {repeat})', rows,
          ('loop', 'scheduled s', 'compiled s', 'rhs evals',
           'us/eval sched', 'us/eval comp', 'compiled/scheduled',
           'target <= 1/20', 'max rel state diff'))


def bench_warm_cache():
    code = textwrap.dedent('''
        import time
        t0 = time.perf_counter()
        import nfblocks as nfb, nfblocks.paper.scenarios as sc
        loop = sc.build(1, 'nfn', T=1.0).system
        t1 = time.perf_counter()
        nfb.simulate(loop, 1.0, backend='compiled')
        t2 = time.perf_counter()
        nfb.simulate(loop, 1.0, backend='compiled')
        t3 = time.perf_counter()
        print(t2 - t1, t3 - t2)
    ''')
    subprocess.run([sys.executable, '-c', code], check=True,
                   capture_output=True)          # warm the cache
    out = subprocess.run([sys.executable, '-c', code], check=True,
                         capture_output=True, text=True).stdout.split()
    first, second = float(out[0]), float(out[1])
    table('2. fresh process, warm disk cache: first vs second compiled run '
          '(scenario 1 NFN, 1 s)',
          [(f'{first:.3f}', f'{second:.3f}', f'{first - second:.3f}',
            'met' if first - second <= 1.0 else 'NOT met')],
          ('first s', 'second s', 'difference s', 'target <= 1 s'))


def bench_sweep(T, n):
    loop = sc.build(1, 'nfn', T=T).system
    gains = np.linspace(10.0, 60.0, n)
    nfb.simulate(loop, 0.05, backend='compiled')

    def sweep(backend):
        return [nfb.simulate(loop, T, backend=backend,
                             params={'Kv': float(k)}) for k in gains]
    tc, rc = _best(lambda: sweep('compiled'), 1)
    ts, rs = _best(lambda: sweep('scheduled'), 1)
    diff = max(np.abs(a.states - b.states).max() for a, b in zip(rc, rs))
    table(f'3. {n}-setting Kv sweep of scenario 1 ({T:g} s each), one loop',
          [(f'{ts:.2f}', f'{tc:.3f}', f'1/{ts / tc:.0f}',
            'met' if tc <= ts / 15 else 'NOT met', f'{diff:.1e}')],
          ('scheduled s', 'compiled s', 'compiled/scheduled',
           'target <= 1/15', 'max state diff'))


def bench_stiff(T_nfn):
    rows = []
    arm = nfb.TwoLinkArm()
    cases = (
        (f'scenario-1 NFN, Lambda 1e4, Kv 1e5, {T_nfn:g} s',
         sc.build(1, 'nfn', T=1.0).system, {'Lambda': 1e4, 'Kv': 1e5},
         T_nfn),
        ('CT-PD, Kp 1e8, Kv 2e4, 1 s',
         nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm)),
         {'Kp': 1e8, 'Kv': 2e4}, 1.0))
    for name, loop, params, T in cases:
        dt = min(0.01, T / 10)
        tr, rr = _best(lambda: nfb.simulate(loop, T, params=params, dt=dt,
                                            backend='scheduled'), 1)
        ti, ri = _best(lambda: nfb.simulate(loop, T, params=params, dt=dt,
                                            backend='scheduled',
                                            solve_ivp_method='Radau'), 1)
        diff = np.abs(rr.states[:, -1] - ri.states[:, -1]).max() / max(
            np.abs(rr.states[:, -1]).max(), 1.0)
        im, zeta = _fast_mode(loop, params, rr)
        rows.append((name, f'{tr:.2f}', rr.nfev, f'{ti:.3f}', ri.nfev,
                     f'{ti / tr:.3g}', 'met' if ti <= tr / 20 else 'NOT met',
                     f'{diff:.1e}', 'met' if diff <= 1e-6 else 'NOT met',
                     f'{im:.3g}', f'{zeta:.2g}'))
    table('4. stiff loops on the scheduled backend: Radau with the loop '
          'Jacobian vs RK45', rows,
          ('loop', 'RK45 s', 'RK45 evals', 'Radau+jac s', 'Radau evals',
           'Radau/RK45', 'target <= 1/20', 'final state rel diff',
           'target <= 1e-6', 'fastest |Im lambda| rad/s', 'its damping'))
    print('An implicit method steps over fast modes that are strongly '
          'damped (damping near 1);\na lightly damped fast oscillation must '
          'be resolved by any accurate method, implicit or not.')


def _fast_mode(loop, params, resp):
    """The loop Jacobian's most oscillatory eigenvalue along ``resp``
    (the largest ``|Im lambda|`` over the stored times after the first
    tenth of the run) and its damping ratio ``-Re lambda / |lambda|``."""
    lj = LoopJacobian(loop)
    lj.update_params(params)
    best = (0.0, 1.0)
    for k in range(resp.time.size // 10, resp.time.size):
        A = lj.jacobian(resp.time[k], resp.states[:, k],
                        np.zeros(loop.ninputs))[0]
        ev = np.linalg.eigvals(A)
        j = int(np.argmax(np.abs(ev.imag)))
        if abs(ev[j].imag) > best[0]:
            best = (abs(ev[j].imag), -ev[j].real / abs(ev[j]))
    lj.update_params(None)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true')
    args = ap.parse_args(argv)
    T = 5.0 if args.quick else 30.0
    print(f'nfblocks {nfb.__version__}, {os.cpu_count()} cores')
    bench_backends(T, 2 if args.quick else 3)
    bench_warm_cache()
    bench_sweep(T, 16 if args.quick else 64)
    bench_stiff(0.01)


if __name__ == '__main__':
    main()
