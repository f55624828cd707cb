"""nfblocks.sweep against the alternatives, in one process.

    python benchmarks/sweep.py            # 30 s runs (about a minute)
    python benchmarks/sweep.py --quick    # 5 s runs

A 64-run Kv x Df sweep (8 x 8) of scenario 1 (NFN) on one compiled loop:

1. two worker processes vs serial: ``workers=2`` as one call (the pool
   started for the call: process start, import, loading the compiled code
   from numba's disk cache), and on a pool that already ran a sweep of this
   loop (the workers keep the loop and its compiled code between calls);
2. serial vs the same sweep written by hand with
   ``control.input_output_response`` on the interconnect (same solver and
   tolerances).  The hand-written loop is timed on 4 settings and
   extrapolated linearly to 64 (the output says so).

Compilation is excluded (a warm-up run first); the records of every
parallel sweep are checked equal to the serial ones.  A machine check runs
plain CPU work in one and in two processes: on shared or oversubscribed
cores it shows how far two workers can go at best.
"""

import argparse
import concurrent.futures as cf
import time

import numpy as np
import control as ct

import nfblocks as nfb
import nfblocks.paper.scenarios as sc
from nfblocks.sweeps._run import _process_context
from backends import table                      # noqa: E402  (same folder)


def _strip(result):
    return [{k: v for k, v in r.items() if k != 'wall_time'} for r in result]


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out



def _busy(n):
    """Plain CPU work, for the machine check."""
    t0, acc = time.perf_counter(), 0
    for i in range(n):
        acc += i * i
    return time.perf_counter() - t0


def machine_check(pool, n=2_000_000):
    """How much slower each of two CPU-bound processes runs than one alone
    (1.0 on two free cores)."""
    list(pool.map(_busy, [10, 10]))
    alone = min(pool.submit(_busy, n).result() for _ in range(2))
    both = max(pool.map(_busy, [n, n]))
    return both / alone


def hand_written(scen, settings):
    """The sweep without nfblocks.sweep/simulate: python-control's solver
    on the interconnect, MSE by hand."""
    idx = [scen.system.output_labels.index(f'e[{i}]') for i in range(2)]
    out = []
    for s in settings:
        resp = ct.input_output_response(
            scen.system, scen.timepts, scen.U, scen.X0, params=s,
            solve_ivp_method='RK45',
            solve_ivp_kwargs={'rtol': nfb.engine.simulation.DEFAULT_RTOL,
                              'atol': nfb.engine.simulation.DEFAULT_ATOL})
        e = resp.outputs[idx]
        out.append(np.mean(e ** 2, axis=1))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='5 s runs')
    args = ap.parse_args(argv)
    T = 5.0 if args.quick else 30.0
    scen = sc.build(1, 'nfn', T=T)
    g = nfb.grid(Kv=np.linspace(10.0, 45.0, 8).tolist(),
                 Df=np.linspace(0.9, 3.6, 8).tolist())
    print(f'scenario 1 (NFN), T = {T:g} s, {len(g)} runs '
          f'(Kv x Df = 8 x 8), compiled backend')
    scen.simulate()                                     # warm-up / compile

    t_serial, serial = _timed(lambda: nfb.sweep(scen, g))
    t_serial2, _ = _timed(lambda: nfb.sweep(scen, g))
    t_serial = min(t_serial, t_serial2)
    assert all(r['status'] == 'ok' for r in serial), serial.failed

    t_cold, cold = _timed(lambda: nfb.sweep(scen, g, workers=2))
    assert _strip(cold) == _strip(serial)
    with cf.ProcessPoolExecutor(2, mp_context=_process_context()) as ex:
        nfb.sweep(scen, g[:8], executor=ex, chunksize=1)  # load the loop
        t_warm, warm = _timed(lambda: nfb.sweep(scen, g, executor=ex))
        t_warm2, _ = _timed(lambda: nfb.sweep(scen, g, executor=ex))
        slow = machine_check(ex)
    t_warm = min(t_warm, t_warm2)
    assert _strip(warm) == _strip(serial)

    n_hand = 4
    t_hand4, hand = _timed(lambda: hand_written(scen, g[:n_hand]))
    t_hand = t_hand4 * len(g) / n_hand
    dev = max(float(np.max(np.abs(np.array(h) - serial[k]['metrics']['mse'])
                           / np.array(h))) for k, h in enumerate(hand))

    table('2 workers vs serial (same records)', [
        ['serial, one compiled loop', f'{t_serial:.2f}', '1.00x', ''],
        ['workers=2, pool started by the call', f'{t_cold:.2f}',
         f'{t_serial / t_cold:.2f}x', ''],
        ['2-process pool that already ran this loop', f'{t_warm:.2f}',
         f'{t_serial / t_warm:.2f}x', 'target >= 1.7x'],
    ], ['sweep', 'seconds', 'vs serial', ''])
    table('serial nfblocks.sweep vs a hand-written sweep', [
        ['control.input_output_response, by hand',
         f'{t_hand:.1f} (extrapolated: {t_hand4:.1f} s for {n_hand} '
         f'runs x {len(g) // n_hand})', '1.0x', ''],
        ['nfblocks.sweep, serial', f'{t_serial:.2f}',
         f'{t_hand / t_serial:.1f}x', 'target >= 15x'],
    ], ['sweep', 'seconds', 'speed-up', ''])
    per_run = sum(r['wall_time'] for r in warm) / sum(
        r['wall_time'] for r in serial)
    print(f'\neach run took {per_run:.2f}x as long in the two workers as '
          f'serially (1.0x on two free cores)')
    print(f'machine check: two CPU-bound Python processes each run '
          f'{slow:.2f}x slower than one alone, so 2 workers can be at most '
          f'about {2 / slow:.2f}x faster than serial on this machine now')
    print(f'largest relative MSE difference, hand-written vs sweep (first '
          f'{n_hand} runs): {dev:.1e}')


if __name__ == '__main__':
    main()
