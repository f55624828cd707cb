"""nfblocks.simulate against control.input_output_response on
python-control's own kind of systems, at the same tolerances.

Three systems of the kinds in python-control's documentation and tests:

  predator-prey   a nonlinear system with states (``ct.nlsys``), 2 states
  static          a system without states (a saturating nonlinearity)
  tf loop         an interconnect of transfer functions (plant, PI
                  controller), a saturation and a summing junction

Each is run by ``control.input_output_response`` and by
``nfblocks.simulate`` (``backend='auto'``, which runs these on the
scheduled backend) at python-control's tolerances (rtol 1e-3, atol 1e-6),
in this process: the first call of simulate on a new system object
(building its backend) and the best of the next ones.  The table gives
wall times, the ratio simulate / input_output_response (below 1: simulate
is faster) and the largest difference of the outputs (they follow the same
solver at the same tolerances, so they agree to its error).

    python benchmarks/python_control.py            # 3 repeats
    python benchmarks/python_control.py --repeat 5
"""

import argparse
import time
import warnings

import numpy as np
import control as ct

import nfblocks as nfb

PC_TOL = dict(rtol=1e-3, atol=1e-6)


def predator_prey():
    """python-control's predator-prey example (hares H, lynxes L)."""
    def rhs(t, x, u, p):
        a, b, c, d, k, r = 3.2, 0.6, 50.0, 0.56, 125.0, 1.6
        H, L = max(x[0], 0.0), max(x[1], 0.0)
        return np.array([(r + u[0]) * H * (1 - H / k) - a * H * L / (c + H),
                         b * a * H * L / (c + H) - d * L])
    sys = ct.nlsys(rhs, None, inputs=1, outputs=2, states=2,
                   name='predprey')
    T = np.linspace(0, 70, 501)
    return sys, T, 0.0, [10.0, 10.0]


def static():
    sys = ct.nlsys(None, lambda t, x, u, p: np.tanh(2 * u), inputs=1,
                   outputs=1, name='static')
    T = np.linspace(0, 10, 2001)
    return sys, T, 1.5 * np.sin(T), None


def tf_loop():
    plant = ct.tf([1], [1, 0.8, 1], inputs='v', outputs='y', name='P')
    pi = ct.tf([2.0, 1.0], [1, 0], inputs='e', outputs='w', name='C')
    sat = ct.nlsys(None, lambda t, x, u, p: np.clip(u, -1.5, 1.5),
                   inputs='w', outputs='v', name='sat')
    err = ct.summing_junction(['r', '-y'], 'e', name='sum')
    loop = ct.interconnect([plant, pi, sat, err], inputs='r', outputs='y',
                           name='tf_loop')
    T = np.linspace(0, 30, 601)
    return loop, T, np.where(T > 1, 1.0, 0.0), None


def _time(fun):
    t0 = time.perf_counter()
    res = fun()
    return time.perf_counter() - t0, res


def measure(make, repeat):
    sys, T, U, X0 = make()
    kw = {} if X0 is None else {'initial_state': X0}
    ref_wall = min(_time(lambda: ct.input_output_response(sys, T, U, **kw))[0]
                   for _ in range(repeat))
    ref = ct.input_output_response(sys, T, U, **kw)
    sys2 = make()[0]                   # a new object: its first call builds
    first, resp = _time(lambda: nfb.simulate(sys2, T, U, **kw, **PC_TOL))
    again = min(_time(lambda: nfb.simulate(sys2, T, U, **kw, **PC_TOL))[0]
                for _ in range(repeat))
    diff = float(np.max(np.abs(np.asarray(resp.outputs)
                               - np.asarray(ref.outputs))))
    return dict(name=sys.name, backend=resp.backend, pc=ref_wall,
                first=first, again=again, diff=diff)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=int, default=3)
    args = ap.parse_args(argv)
    warnings.simplefilter('ignore')
    rows = [measure(m, args.repeat) for m in (predator_prey, static,
                                                tf_loop)]
    print(f"nfblocks.simulate / control.input_output_response at rtol 1e-3, "
          f"atol 1e-6 (best of {args.repeat}; control {ct.__version__})")
    print(f"{'system':<10} {'backend':<10} {'iorsp s':>9} {'first s':>9} "
          f"{'again s':>9} {'first/io':>9} {'again/io':>9} {'max |dy|':>9}")
    for r in rows:
        print(f"{r['name']:<10} {r['backend']:<10} {r['pc']:9.4f} "
              f"{r['first']:9.4f} {r['again']:9.4f} "
              f"{r['first'] / r['pc']:9.2f} {r['again'] / r['pc']:9.2f} "
              f"{r['diff']:9.1e}")


if __name__ == '__main__':
    main()
