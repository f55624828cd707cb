"""The UR5 NFN loop on the compiled backend against the scheduled backend.

    python benchmarks/robots.py            # 30 s of the loop (a few minutes)
    python benchmarks/robots.py --quick    # 5 s

Needs the ``robots`` extra (Pinocchio and example-robot-data).  One
process, one table, each row a ratio against the scheduled backend:

* compiled: the generated numba module of the loop, the UR5's dynamics the
  serial-chain kernel of :mod:`nfblocks.models.serial_kernels`
  (compilation excluded: a warm-up run first);
* scheduled: the same loop, each block's compiled kernel called from
  Python;
* scheduled, Pinocchio plant: the same loop with a plant whose dynamics
  call Pinocchio's ``aba`` from Python (a :class:`~nfblocks.Manipulator`
  of our own, so the plant runs as a user's model), the baseline a
  Pinocchio user would write.

The NFN's centres come from :func:`nfblocks.nfn_centres` along the
reference (a 0.4 rad sinusoid about a bent pose, the arm starting on it).
"""

import argparse

import numpy as np

import nfblocks as nfb
from backends import _best

OFFSET = np.array([0.0, -1.2, 1.5, -1.0, 1.4, 0.0])


class PinocchioArm:
    """A Manipulator whose forward dynamics is Pinocchio's ``aba`` (and
    whose other terms are the SerialArm's), for the baseline row."""

    def __init__(self, arm):
        import pinocchio
        self._pin, self.arm, self.n = pinocchio, arm, arm.n
        self._model = arm.pinocchio_model()
        self._data = self._model.createData()

    def forward_dynamics(self, q, dq, tau, tau_d=None):
        eff = np.asarray(tau, float) - (0.0 if tau_d is None else tau_d)
        return np.array(self._pin.aba(self._model, self._data, q, dq, eff))

    def __getattr__(self, name):           # inertia, gravity, ... unchanged
        return getattr(self.__dict__['arm'], name)


def ur5_loop(arm, T):
    n = arm.n
    phase = np.array([0.0 if i % 2 == 0 else np.pi / 2 for i in range(n)])
    ref = nfb.sinusoid_reference(amplitude=0.4, phase=phase, offset=OFFSET)
    centres = nfb.nfn_centres(arm, ref, T)
    nfn = nfb.nfn_estimator(centres, Df=1.5, modification=None)
    plant = nfb.arm_plant(arm, q0=0.4 * np.sin(phase) + OFFSET,
                          dq0=0.4 * np.cos(phase))
    return nfb.closed_loop(plant, nfn, ref)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true')
    args = ap.parse_args(argv)
    T = 5.0 if args.quick else 30.0
    import example_robot_data
    arm = nfb.SerialArm.from_pinocchio(example_robot_data.load('ur5').model)
    loop = ur5_loop(arm, T)
    slow = ur5_loop(PinocchioArm(arm), T)
    nfb.simulate(loop, 0.05, backend='compiled')              # compile
    nfb.simulate(loop, 0.05, backend='scheduled')
    tc, rc = _best(lambda: nfb.simulate(loop, T, backend='compiled'), 3)
    ts, rs = _best(lambda: nfb.simulate(loop, T, backend='scheduled'), 1)
    tp, rp = _best(lambda: nfb.simulate(slow, T, backend='scheduled'), 1)
    scale = max(np.abs(rs.states).max(), 1.0)
    rows = []
    for name, t, r in (('compiled', tc, rc), ('scheduled', ts, rs),
                       ('scheduled, Pinocchio plant', tp, rp)):
        diff = np.abs(r.states[:, -1] - rs.states[:, -1]).max() / scale
        rows.append((name, f'{t:.3f}', r.nfev, f'{t / r.nfev * 1e6:.1f}',
                     f'1/{ts / t:.1f}' if t < ts else f'{t / ts:.2f}',
                     f'1/{tp / t:.1f}' if t < tp else f'{t / tp:.2f}',
                     f'{diff:.1e}'))
    print(f'nfblocks {nfb.__version__}: UR5 NFN loop ({loop.nstates} '
          f'states), {T:g} s, RK45 rtol 1e-7 atol 1e-9')
    header = ('backend', 'wall s', 'rhs evals', 'us/eval', 'vs scheduled',
              'vs Pinocchio plant', 'final state diff vs scheduled')
    widths = [max(len(h), *(len(str(r[i])) for r in rows))
              for i, h in enumerate(header)]
    for r in (header, *rows):
        print('  '.join(str(c).ljust(w) for c, w in zip(r, widths)))
    met = tc <= tp / 20
    print(f'target: compiled <= 1/20 of the scheduled backend with '
          f'Pinocchio: {"met" if met else "NOT met"} (1/{tp / tc:.1f})')


if __name__ == '__main__':
    main()
