"""
NFN on a three-link arm, against CT-PD and plain PD
===================================================

No block is tied to two joints: the estimator, filtered error, torque sum
and plant all take their size from the model.  With n = 3 the NFN input x
has 5n = 15 entries, first-order terms give Lf = 15, and five output
partitions per joint make 225 weights.  The loop is built with
:func:`nfblocks.closed_loop` and run on q_d = [sin t, cos t, sin t] from
rest, next to two baselines on the same arm:

* CT-PD (:func:`nfblocks.ctpd_controller`) with the exact model,
  Kp = 100, Kv = 20;
* plain PD without a model, ``tau = Kp e + Kd de`` with the same gains: the
  PID block of ``examples/own_blocks.py`` (next to this file) with Ki = 0.

It prints, for each run, the loop's state count and the MSE per joint over
t >= 5 s, and writes ``three_link.png`` (the tracking errors of the three
runs) into the output folder::

    python examples/three_link_nfn.py [--T 20] [--out DIR] [--backend auto]

``--out`` defaults to the current folder; ``--backend`` is passed to
:func:`nfblocks.simulate`.
"""

import argparse
import os

import numpy as np

import nfblocks as nfb
from nfblocks.plotting import plot_errors

from own_blocks import pid          # examples/own_blocks.py, next to this file


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().partition('\n')[0])
    ap.add_argument('--T', type=float, default=20.0,
                    help='horizon (s), default 20; the MSE is over t >= 5 s')
    ap.add_argument('--out', default='.',
                    help='folder for three_link.png (default: the current one)')
    ap.add_argument('--backend', default='auto',
                    help="nfblocks.simulate's backend (default auto)")
    args = ap.parse_args(argv)
    if args.T <= 5.0:
        ap.error(f'--T must be above 5 s (the MSE is over t >= 5 s), got '
                 f'{args.T:g}')
    os.makedirs(args.out, exist_ok=True)

    arm = nfb.ThreeLinkArm(m=(1.0, 1.0, 0.5), a=(1.0, 0.8, 0.5))
    ref = nfb.sinusoid_reference(phase=[0.0, np.pi / 2, 0.0], n=3)
    # output-partition centres per joint (N m): spread over the range of the
    # joint's torque along the trajectory, increasing, as in the paper
    centres = [[-40, -15, 30, 75, 110],
               [-20, 0, 25, 50, 80],
               [-10, -2, 5, 12, 20]]
    nfn = nfb.nfn_estimator(centres, Df=[1.8, 1.5, 1.5], modification=None)
    loops = {
        'NFN (v = 300 e)': nfb.closed_loop(
            nfb.arm_plant(arm), nfn, ref,
            robust=nfb.robust_term('linear', 300.0, n=3)),
        'CT-PD, exact model': nfb.closed_loop(
            nfb.arm_plant(arm), nfb.ctpd_controller(arm, 100.0, 20.0), ref),
        'plain PD, no model': nfb.closed_loop(
            nfb.arm_plant(arm), pid(n=3, Kp=100.0, Ki=0.0, Kd=20.0), ref),
    }
    resps = {}
    for label, loop in loops.items():
        resp = nfb.simulate(loop, args.T, backend=args.backend)
        resps[label] = resp
        late = resp.time >= 5.0
        e = np.vstack([resp.outputs[resp.output_labels.index(f'e[{i}]')]
                       for i in range(3)])
        print(f'{label:<20} states {loop.nstates:4d}  MSE(t >= 5 s) per joint: '
              + ', '.join(f'{v:.3g}' for v in np.mean(e[:, late] ** 2, axis=1)))
    fig = plot_errors(resps, 'Three-link arm: tracking errors')
    path = os.path.join(args.out, 'three_link.png')
    fig.savefig(path, dpi=100)
    print('wrote', path)
    return resps


if __name__ == '__main__':
    main()
