"""
The paper's scenario 1 with the plant as an FMU
===============================================

Three runs of the same loop (NFN estimator, filtered error, torque sum,
sinusoid reference, no disturbance, v = 0: the paper's scenario 1):

1. the Python plant (:func:`nfblocks.arm_plant`),
2. the bundled FMU as a Model Exchange block (:func:`nfblocks.fmu_plant`)
   in the same closed loop and with the same solver settings,
3. the bundled FMU as a Co-Simulation slave (:func:`nfblocks.cosimulate`,
   1 ms step by default), the rest of the loop integrated between
   communication points.

The bundled FMU is built with the system C compiler on first use and
cached (:func:`nfblocks.fmu.bundled_arm_fmu`); it needs fmpy
(``pip install 'nfblocks[fmu]'``).

It prints the MSE per joint of each run, the largest deviation of q from
the Python-plant run and the wall time, and writes ``fmu_scenario1.png``
(the tracking errors of the three runs) into the output folder::

    python examples/fmu_scenario1.py [--T 30] [--step 1e-3] [--out DIR]
                                     [--backend auto]

``--out`` defaults to the current folder; ``--backend`` is passed to
:func:`nfblocks.simulate` for the Python-plant run (the FMU block runs on
the scheduled backend in any case).
"""

import argparse
import os
import time

import numpy as np

import nfblocks as nfb
from nfblocks import fmu as nfmu
from nfblocks.paper.scenarios import PAPER_MSE, build, metrics


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().partition('\n')[0])
    ap.add_argument('--T', type=float, default=30.0, help='horizon (s), default 30')
    ap.add_argument('--step', type=float, default=1e-3,
                    help='co-simulation communication step (s), default 1e-3')
    ap.add_argument('--out', default='.',
                    help='folder for fmu_scenario1.png (default: the current one)')
    ap.add_argument('--backend', default='auto',
                    help="nfblocks.simulate's backend for the Python-plant run")
    args = ap.parse_args(argv)
    if not 0.0 < args.step < args.T:
        ap.error(f'--step must be positive and below --T, got {args.step:g}')
    os.makedirs(args.out, exist_ok=True)

    path = nfmu.bundled_arm_fmu()           # built with the C compiler on first use
    sc = build(1, 'nfn', T=args.T)

    runs = {}
    t = time.perf_counter()
    runs['Python plant'] = sc.simulate(backend=args.backend)
    times = {'Python plant': time.perf_counter() - t}

    # 2. Model Exchange: the FMU block replaces the Python plant in the same loop
    me_loop = nfmu.replace_subsystem(sc.system, nfb.fmu_plant(path))
    t = time.perf_counter()
    runs['FMU, Model Exchange'] = nfb.simulate(me_loop, sc.timepts, sc.U, sc.X0,
                                             backend='scheduled')
    times['FMU, Model Exchange'] = time.perf_counter() - t

    # 3. Co-Simulation: the FMU integrates itself (RK4 inside), the master
    #    integrates the rest of the loop between communication points
    t = time.perf_counter()
    runs[f'FMU, Co-Simulation {args.step:g} s'] = nfb.cosimulate(
        path, sc.system, sc.T, args.step, X0=sc.X0, timepts=sc.timepts)
    times[f'FMU, Co-Simulation {args.step:g} s'] = time.perf_counter() - t

    ref = runs['Python plant']
    iq = [ref.output_labels.index(s) for s in ('q[0]', 'q[1]')]
    print(f"scenario 1, T = {sc.T:g} s, output grid {sc.timepts[1] - sc.timepts[0]:g} s")
    print(f"{'run':<30} {'MSE e1':>10} {'MSE e2':>10} {'max|q - q_py|':>14} {'time (s)':>9}")
    for name, resp in runs.items():
        m = metrics(resp)
        dev = np.abs(resp.outputs[iq] - ref.outputs[iq]).max()
        print(f"{name:<30} {m['mse'][0]:>10.6f} {m['mse'][1]:>10.6f} {dev:>14.3g} "
              f"{times[name]:>9.2f}")
    paper = PAPER_MSE[1]['nfn']             # the paper's 30 s runs, section 6.1
    print(f"{'paper (NFN), for reference':<30} {paper[0]:>10.4f} {paper[1]:>10.4f}")

    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    for name, resp in runs.items():
        for i, ax in enumerate(axes):
            ax.plot(resp.time, resp.outputs[resp.output_labels.index(f'e[{i}]')],
                    label=name, lw=1)
    for i, ax in enumerate(axes):
        ax.set_ylabel(f'e{i + 1} (rad)')
        ax.grid(alpha=0.3)
    axes[0].legend()
    axes[-1].set_xlabel('t (s)')
    fig.suptitle('Scenario 1: Python plant vs FMU plant (ME and CS)')
    path = os.path.join(args.out, 'fmu_scenario1.png')
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")
    return runs


if __name__ == '__main__':
    main()
