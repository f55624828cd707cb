"""Speed of the Model Exchange FMU plant against the Python plant.

Runs the paper's scenario 1 (NFN, no disturbance, v = 0) with the Python
plant (nfblocks.arm_plant) and with the bundled FMU through
nfblocks.fmu_plant, in one process, same solver settings, and prints the
ratio of the wall-clock times (target: at most 1.5x), for both evaluators of
nfblocks.simulate (the scheduled one and python-control's own).  Also times
one right-hand-side call of each plant block alone, and the co-simulation
master for reference.  Each figure is the best of --repeat runs.

    python benchmarks/fmu_plant.py [--T 10] [--repeat 3]
"""

import argparse
import time

import numpy as np

import nfblocks as nfb
from nfblocks import fmu as nfmu
from nfblocks.paper.scenarios import build


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--T', type=float, default=10.0, help='horizon (s), default 10')
    ap.add_argument('--repeat', type=int, default=3, help='runs per figure, default 3')
    args = ap.parse_args(argv)

    path = nfmu.bundled_arm_fmu()
    sc = build(1, 'nfn', T=args.T)
    py_loop = sc.system
    fmu_loop = nfmu.replace_subsystem(py_loop, nfmu.fmu_plant(path))

    rows = []
    for label in ('scheduled', 'python-control'):
        run = lambda loop: nfb.simulate(loop, sc.timepts, sc.U, sc.X0, backend=label)  # noqa: E731
        run(py_loop), run(fmu_loop)                       # warm up
        tp, rp = best(lambda: run(py_loop), args.repeat)
        tf, rf = best(lambda: run(fmu_loop), args.repeat)
        diff = np.abs(rf.states - rp.states).max()
        rows.append((f'scenario 1, {args.T:g} s, evaluator {label}', tp, tf, rp.nfev, diff))

    # one plant right-hand-side call
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=4), rng.normal(size=4)
    pp, pf = nfb.arm_plant(nfb.TwoLinkArm()), nfmu.fmu_plant(path)
    n = 20000

    def loop_calls(p):
        for _ in range(n):
            p._rhs(0.0, x, u)
    tp, _ = best(lambda: loop_calls(pp), args.repeat)
    tf, _ = best(lambda: loop_calls(pf), args.repeat)
    rows.append(('plant right-hand side alone (per call, us)', tp / n * 1e6, tf / n * 1e6,
                 None, np.abs(pp._rhs(0.0, x, u) - pf._rhs(0.0, x, u)).max()))

    print(f"{'measurement':<48} {'Python':>10} {'ME FMU':>10} {'ratio':>7} {'nfev':>6} "
          f"{'max |diff|':>11}")
    for name, a, b, nfev, diff in rows:
        print(f"{name:<48} {a:>10.4g} {b:>10.4g} {b / a:>7.3f} "
              f"{'' if nfev is None else nfev:>6} {diff:>11.3g}")
    worst = max(r[2] / r[1] for r in rows[:2])
    print(f"\nworst loop ratio ME FMU / Python: {worst:.3f} (target <= 1.5: "
          f"{'met' if worst <= 1.5 else 'NOT met'})")

    tc, rc = best(lambda: nfmu.cosimulate(path, py_loop, sc.T, 1e-3, timepts=sc.timepts), 1)
    iq = [rc.output_labels.index(s) for s in ('q[0]', 'q[1]')]
    err = np.abs(rc.outputs[iq] - rp.outputs[[rp.output_labels.index(s) for s in
                                              ('q[0]', 'q[1]')]]).max()
    print(f"co-simulation (CS FMU, step 1 ms, RK4 rest): {tc:.3g} s, max |q - q_continuous| "
          f"= {err:.3g} rad")


if __name__ == '__main__':
    main()
