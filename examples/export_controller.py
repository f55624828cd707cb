"""
The NFN controller exported as an FMU, against the arm FMU
==========================================================

The controller of the paper's scenario 1 (sinusoid reference, filtered
error, NFN estimator, torque sum: inputs ``q``, ``dq``, outputs ``tau``,
100 states, the NFN weights) is exported as a standalone FMI 2.0 FMU with
:func:`nfblocks.fmu.export`: its binary holds the controller's compiled
code and needs neither Python nor nfblocks, so any FMI tool can run it.
Here it is run as one of two Co-Simulation FMUs, beside the bundled arm
FMU, by :func:`nfblocks.cosimulate`, and compared with the co-simulation of
the arm FMU and the controller's Python blocks.

It prints the export time, the FMU's variables, the MSE per joint of both
runs (of q - qd over the whole run) and their largest difference, and writes ``nfn_controller.fmu`` and
``export_controller.png`` (the tracking errors of both runs) into the
output folder::

    python examples/export_controller.py [--T 30] [--step 1e-3] [--out DIR]

``--out`` defaults to the current folder.  Needs fmpy and a C compiler
(``pip install 'nfblocks[fmu]'``).
"""

import argparse
import os
import time
import warnings

import control as ct

import nfblocks as nfb
from nfblocks import fmu as nfmu
from nfblocks.paper.scenarios import build

SIGNALS_IN = ['q[0]', 'q[1]', 'dq[0]', 'dq[1]']


def controller(loop):
    """The loop without its plant: inputs q, dq; outputs tau."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')                # e, de: not needed
        return ct.interconnect(
            [b for b in loop.syslist if b.name != 'plant'],
            inplist=SIGNALS_IN, inputs=SIGNALS_IN,
            outlist=['tau[0]', 'tau[1]'], outputs=['tau[0]', 'tau[1]'],
            name='nfn_controller')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().partition('\n')[0])
    ap.add_argument('--T', type=float, default=30.0, help='horizon (s), default 30')
    ap.add_argument('--step', type=float, default=1e-3,
                    help='communication step (s), default 1e-3')
    ap.add_argument('--out', default='.',
                    help='folder for the FMU and the figure (default: the current one)')
    args = ap.parse_args(argv)
    if not 0.0 < args.step < args.T:
        ap.error(f'--step must be positive and below --T, got {args.step:g}')
    os.makedirs(args.out, exist_ok=True)

    sc = build(1, 'nfn', T=args.T)
    t = time.perf_counter()
    path = nfmu.export(controller(sc.system),
                       os.path.join(args.out, 'nfn_controller.fmu'),
                       kind='cs', step=args.step)
    print(f'exported {path} in {time.perf_counter() - t:.1f} s')
    import fmpy
    md = fmpy.read_model_description(str(path))
    kinds = {}
    for v in md.modelVariables:
        kinds.setdefault(v.causality, []).append(v.name)
    print(f"  inputs {kinds['input']}, outputs {kinds['output']}, "
          f"{len(kinds['local']) // 2} states, {len(kinds['parameter'])} "
          f"parameters ({', '.join(kinds['parameter'][:3])}, ...)")

    arm = nfmu.bundled_arm_fmu()
    runs = {
        'arm FMU + controller FMU': nfb.cosimulate(
            {'plant': arm, 'controller': str(path)}, [], args.T, args.step),
        'arm FMU + Python blocks': nfb.cosimulate(arm, sc.system, args.T,
                                                  args.step),
    }
    import matplotlib.pyplot as plt
    ref = runs['arm FMU + Python blocks']
    qd = ref.outputs[[ref.output_labels.index(f'qd[{j}]') for j in range(2)]]
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    q = {}
    for label, r in runs.items():
        assert (r.time == ref.time).all()          # the same fixed grid
        q[label] = r.outputs[[r.output_labels.index(f'q[{j}]') for j in range(2)]]
        e = q[label] - qd
        mse = (e ** 2).mean(axis=1)
        print(f'{label:26s} MSE per joint {mse[0]:.4g}, {mse[1]:.4g}')
        for j, ax in enumerate(axes):
            ax.plot(r.time, e[j], label=label, lw=0.8)
            ax.set_ylabel(f'e{j + 1} (rad)')
    a, b = q.values()
    print(f'largest difference of q between the runs: {abs(a - b).max():.2e} rad')
    axes[0].legend()
    axes[1].set_xlabel('t (s)')
    fig.suptitle('Scenario 1: the NFN controller as an FMU')
    fig.tight_layout()
    out = os.path.join(args.out, 'export_controller.png')
    fig.savefig(out, dpi=120)
    print(f'wrote {out}')


if __name__ == '__main__':
    main()
