"""What exporting a loop as an FMU costs, and how fast the FMU runs.

    python benchmarks/fmu_export.py [--T 30]

1. The export of the paper's scenario-1 NFN controller (inputs q, dq;
   output tau; 100 states) and of the whole scenario-1 loop, each in a
   fresh child process: first on empty caches (a new NFBLOCKS_CACHE_DIR and
   NUMBA_CACHE_DIR), then again on the caches that left (the loop's module
   cached; the FMU's entry compiles again). Baseline: the first
   ``backend='compiled-inline'`` run of the same loop in the same process
   tree, which compiles the same code once.
2. Running them: the controller FMU beside the arm FMU in
   ``nfb.cosimulate`` (two FMUs, 1-ms step) against the arm FMU with the
   controller's Python blocks; the whole loop as Model Exchange in fmpy's
   CVode (rtol 1e-10) against ``nfb.simulate`` (compiled, rtol 1e-7).
   Each with the largest difference of q.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap

from backends import table

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..', 'examples'))

_CHILD = textwrap.dedent(r'''
    import json, sys, time, warnings
    warnings.simplefilter('ignore')
    sys.path.insert(0, sys.argv[2])
    import nfblocks as nfb
    from export_controller import controller
    what, mode, out = sys.argv[1], sys.argv[3], sys.argv[4]
    s = nfb.scenarios.build(1, 'nfn')
    system = controller(s.system) if what == 'controller' else s.system
    t = time.perf_counter()
    if mode == 'inline':
        nfb.simulate(system, 0.01, backend='compiled-inline')
    else:
        nfb.fmu.export(system, out, progress=False,
                       kind='cs' if what == 'controller' else 'me')
    print(json.dumps(time.perf_counter() - t))
''')


def child(what, mode, env, out, examples):
    proc = subprocess.run([sys.executable, '-c', _CHILD, what, examples, mode, out],
                          env=env, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--T', type=float, default=30.0, help='horizon (s), default 30')
    args = ap.parse_args(argv)
    examples = os.path.join(HERE, '..', 'examples')
    tmp = tempfile.mkdtemp(prefix='nfb-bench-export-')
    rows, files = [], {}
    for what in ('controller', 'loop'):
        inline_env = dict(os.environ, NFBLOCKS_CACHE_DIR=os.path.join(tmp, f'i-{what}'),
                          NUMBA_CACHE_DIR=os.path.join(tmp, f'in-{what}'))
        env = dict(os.environ, NFBLOCKS_CACHE_DIR=os.path.join(tmp, f'c-{what}'),
                   NUMBA_CACHE_DIR=os.path.join(tmp, f'n-{what}'))
        files[what] = os.path.join(tmp, f'{what}.fmu')
        base = child(what, 'inline', inline_env, '-', examples)
        first = child(what, 'export', env, files[what], examples)
        warm = child(what, 'export', env, files[what], examples)
        rows.append((f'scenario 1 {what}', f'{base:.1f}', f'{first:.1f}',
                     f'{first / base:.2f}', f'{warm:.1f}', f'{warm / base:.2f}'))
    table('1. export (s), fresh process each; baseline: the first compiled-inline '
          'run of the same loop, empty caches',
          rows, ('system', 'compiled-inline', 'export, empty', 'ratio',
                 'export, warm', 'ratio'))

    import time
    import warnings
    import numpy as np
    import fmpy
    import nfblocks as nfb
    warnings.simplefilter('ignore')
    s = nfb.scenarios.build(1, 'nfn', T=args.T)
    arm = nfb.fmu.bundled_arm_fmu()
    t = time.perf_counter()
    py = nfb.cosimulate(arm, s.system, args.T, 1e-3)
    t_py = time.perf_counter() - t
    t = time.perf_counter()
    two = nfb.cosimulate({'plant': arm, 'controller': files['controller']}, [],
                         args.T, 1e-3)
    t_two = time.perf_counter() - t
    q = lambda r: r.outputs[[r.output_labels.index(f'q[{j}]') for j in range(2)]]  # noqa
    nfb.simulate(s.system, s.T)                        # compile (cached)
    t = time.perf_counter()
    ref = nfb.simulate(s.system, s.T)
    t_sim = time.perf_counter() - t
    t = time.perf_counter()
    me = fmpy.simulate_fmu(files['loop'], fmi_type='ModelExchange', stop_time=args.T,
                           output_interval=0.01, relative_tolerance=1e-10,
                           output=['q[0]', 'q[1]'])
    t_me = time.perf_counter() - t
    qme = np.vstack([np.interp(ref.time, me['time'], me[f'q[{j}]']) for j in range(2)])
    table(f'2. running them, {args.T:g} s',
          [('co-simulation, 1 ms: arm FMU + controller', f'{t_py:.2f} (Python blocks)',
            f'{t_two:.2f} (FMU)', f'{t_two / t_py:.2f}',
            f'{np.abs(q(two) - q(py)).max():.1e}'),
           ('whole loop: simulate vs fmpy ME (CVode 1e-10)', f'{t_sim:.2f} (simulate)',
            f'{t_me:.2f} (FMU)', f'{t_me / t_sim:.2f}',
            f'{np.abs(qme - q(ref)).max():.1e}')],
          ('run', 'baseline (s)', 'exported (s)', 'ratio', 'max |q diff| rad'))


if __name__ == '__main__':
    main()
