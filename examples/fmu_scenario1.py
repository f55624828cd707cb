"""The paper's scenario 1 with the plant as an FMU, side by side with the
Python plant.

Three runs of the same loop (NFN estimator, filtered error, torque sum,
sinusoid reference, no disturbance, v = 0: the paper's scenario 1):

1. the Python plant (nfblocks.arm_plant),
2. the bundled FMU as a Model Exchange block (nfblocks.fmu_plant) in the same
   closed loop and with the same solver settings,
3. the bundled FMU as a Co-Simulation slave (nfblocks.cosimulate, 1 ms step),
   the rest of the loop integrated between communication points.

Prints the MSE per joint of each run and the largest deviation of q from the
Python-plant run; with --plot FILE also draws the tracking errors.

    python examples/fmu_scenario1.py [--T 30] [--step 1e-3] [--plot fmu.png]
"""

import argparse
import time

import numpy as np

import nfblocks as nfb
from nfblocks import fmu as nfmu
from nfblocks.paper.scenarios import build, metrics


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--T', type=float, default=30.0, help='horizon (s), default 30')
    ap.add_argument('--step', type=float, default=1e-3,
                    help='co-simulation communication step (s), default 1e-3')
    ap.add_argument('--plot', metavar='FILE', help='save a figure of e(t) to FILE')
    args = ap.parse_args(argv)

    path = nfmu.bundled_arm_fmu()           # built with the C compiler on first use
    sc = build(1, 'nfn', T=args.T)

    runs = {}
    t = time.perf_counter()
    runs['Python plant'] = sc.simulate()
    times = {'Python plant': time.perf_counter() - t}

    # 2. Model Exchange: the FMU block replaces the Python plant in the same loop
    me_loop = nfmu.replace_subsystem(sc.system, nfb.fmu_plant(path))
    t = time.perf_counter()
    runs['FMU, Model Exchange'] = nfb.simulate(me_loop, sc.timepts, sc.U, sc.X0)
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
    print(f"{'paper (NFN), for reference':<30} {0.0843:>10.4f} {0.0274:>10.4f}")

    if args.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
        for name, resp in runs.items():
            for i, ax in enumerate(axes):
                ax.plot(resp.time, resp.outputs[resp.output_labels.index(f'e[{i}]')],
                        label=name, lw=1)
        for i, ax in enumerate(axes):
            ax.set_ylabel(f'e{i + 1} (rad)')
        axes[0].legend()
        axes[-1].set_xlabel('t (s)')
        fig.suptitle('Scenario 1: Python plant vs FMU plant (ME and CS)')
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == '__main__':
    main()
