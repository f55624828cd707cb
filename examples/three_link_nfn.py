"""The NFN controller on a three-link planar arm: no block is tied to two
joints.

The estimator, filtered error, torque sum and plant all take their size from
the model (n = 3: the NFN input x has 5n = 15 entries, first-order terms give
Lf = 15, five output partitions per joint, 225 weights). The loop is built
with closed_loop() and compared with CT-PD using the exact model and with
plain PD (no model), on q_d = [sin t, cos t, sin t].

    python examples/three_link_nfn.py [--T 20] [--out DIR]

Prints the MSE per joint over t >= 5 s and writes three_link.png.
"""

import argparse
import os

import numpy as np

import nfblocks as nfb
from nfblocks.plotting import plot_errors


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--T', type=float, default=20.0, help='horizon (s)')
    ap.add_argument('--out', default='.', help='directory for the figure')
    args = ap.parse_args(argv)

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
            nfb.arm_plant(arm), nfb.ctpd_controller(arm), ref),
    }
    resps = {}
    for label, loop in loops.items():
        resp = nfb.simulate(loop, args.T)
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


if __name__ == '__main__':
    main()
