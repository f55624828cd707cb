"""
Write your own blocks: a PID controller and a sliding-mode term
===============================================================

Each is an :class:`nfblocks.Block` of about twenty lines: signals, params
with defaults, the kernels written once (they run in Python, on the
scheduled backend and compiled by numba), and an analytic Jacobian.  The
script runs both in loops with the bundled blocks: the PID on the paper's
arm, and the NFN loop of scenario 2 (tau_d = 20 N m) with the sliding-mode
term ``v = -k sat(r / phi)`` as its robustifying term.  It runs each loop
on each backend asked for, retunes the PID's ``Kp`` through params without
rebuilding the loop, and linearizes the PID loop along its run.

It prints a table (loop, backend, wall time, largest tracking error over
the second half of the run) and the linearization's method, and writes
``own_blocks.png`` (the PID loop's tracking errors) into the output
folder::

    python examples/own_blocks.py [--T 10] [--out DIR]
                                  [--backends compiled,scheduled,python-control]

``--out`` defaults to the current folder.  The first backend of
``--backends`` also runs the retuned PID loops.  ``docs/own_blocks.md``
explains the block contract.
"""

import argparse
import os

import numpy as np

import nfblocks as nfb

BACKENDS = ('compiled', 'scheduled', 'python-control')


# -- a PID controller on the tracking error: tau = Kp e + Ki int(e) + Kd de --

def pid_update(t, x, u, p, dx):
    n = dx.size
    for i in range(n):
        dx[i] = u[i]                       # the integral of e


def pid_output(t, x, u, p, y):
    n = y.size
    for i in range(n):
        y[i] = p.Kp * u[i] + p.Ki * x[i] + p.Kd * u[n + i]


def pid_jacobian(t, x, u, p):
    n = x.size
    eye, zero = np.eye(n), np.zeros((n, n))
    return (zero, np.hstack([eye, zero]), p.Ki * eye,
            np.hstack([p.Kp * eye, p.Kd * eye]))


def pid(n=2, Kp=100.0, Ki=50.0, Kd=20.0, name='pid'):
    """PID block: inputs e[i], de[i]; states the integral of e; outputs
    tau[i]; params Kp, Ki, Kd."""
    return nfb.Block(
        pid_update, pid_output, jacobian=pid_jacobian, name=name,
        inputs=[f'e[{i}]' for i in range(n)] + [f'de[{i}]' for i in range(n)],
        outputs=[f'tau[{i}]' for i in range(n)],
        states=[f'ie[{i}]' for i in range(n)],
        params={'Kp': Kp, 'Ki': Ki, 'Kd': Kd},
        feedthrough=True)


# -- a sliding-mode robust term with a boundary layer: v = -k sat(r / phi) --

def smc_output(t, x, u, p, y):
    for i in range(y.size):
        s = u[i] / p.phi
        y[i] = -p.k * (s if abs(s) < 1.0 else (1.0 if s > 0 else -1.0))


def smc_jacobian(t, x, u, p):
    slope = np.where(np.abs(u / p.phi) < 1.0, -p.k / p.phi, 0.0)
    n = u.size
    return np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), np.diag(slope)


def sliding_mode(n=2, k=50.0, phi=0.05, name='robust'):
    """Sliding-mode robustifying term: input r[i], output v[i]."""
    return nfb.Block(
        None, smc_output, jacobian=smc_jacobian, name=name,
        inputs=[f'r[{i}]' for i in range(n)],
        outputs=[f'v[{i}]' for i in range(n)],
        params={'k': k, 'phi': phi},
        feedthrough=np.eye(n, dtype=bool))


def loops():
    """The two loops: PID on the paper's arm; the NFN with the sliding-mode
    term and the scenario-2 disturbance."""
    arm = nfb.TwoLinkArm()
    pid_loop = nfb.closed_loop(nfb.arm_plant(arm), pid(), name='pid_loop')
    s = nfb.scenarios.build(2, 'nfn').system
    nfn = [b for b in s.syslist if b.name == 'nfn'][0]
    smc_loop = nfb.closed_loop(nfb.arm_plant(arm), nfn,
                               disturbance=nfb.constant_disturbance(20.0),
                               robust=sliding_mode(), name='smc_loop')
    return pid_loop, smc_loop


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().partition('\n')[0])
    ap.add_argument('--out', default='.',
                    help='folder for own_blocks.png (default: the current one)')
    ap.add_argument('--T', type=float, default=10.0,
                    help='horizon (s), default 10')
    ap.add_argument('--backends', default=','.join(BACKENDS),
                    help='comma-separated backends to run the loops on '
                         f'(default {",".join(BACKENDS)})')
    args = ap.parse_args(argv)
    backends = [b.strip() for b in args.backends.split(',') if b.strip()]
    bad = [b for b in backends if b not in BACKENDS]
    if bad or not backends:
        ap.error(f'--backends takes a comma-separated list of '
                 f'{", ".join(BACKENDS)}; got {args.backends!r}')
    if args.T <= 1.0:
        ap.error(f'--T must be above 1 s, got {args.T:g}')
    os.makedirs(args.out, exist_ok=True)

    pid_loop, smc_loop = loops()
    rows = []
    for loop in (pid_loop, smc_loop):
        for backend in backends:
            resp = nfb.simulate(loop, args.T, backend=backend)
            e = resp.outputs[[loop.output_labels.index(f'e[{i}]')
                              for i in range(2)]]
            late = resp.time >= args.T / 2
            rows.append((loop.name, backend, resp.wall_time,
                         np.abs(e[:, late]).max()))
    # one built loop, retuned through params: nothing is rebuilt or recompiled
    for gain in (100.0, 400.0):
        resp = nfb.simulate(pid_loop, args.T, params={'Kp': gain},
                            backend=backends[0])
        e = resp.outputs[[pid_loop.output_labels.index(f'e[{i}]')
                          for i in range(2)]]
        rows.append((f'pid_loop Kp={gain:g}', resp.backend, resp.wall_time,
                     np.abs(e[:, resp.time >= args.T / 2]).max()))
    print(f"{'loop':<22} {'backend':<15} {'wall s':>8} {'max|e| 2nd half':>16}")
    for name, backend, wall, emax in rows:
        print(f'{name:<22} {backend:<15} {wall:8.3f} {emax:16.3g}')
    resp = nfb.simulate(pid_loop, args.T, backend=backends[0])
    lin = nfb.linearize_along(pid_loop, resp, times=resp.time[::50])
    print(f'linearize_along: {len(lin)} points, method {lin.method}, '
          f'largest frozen-pole real part after 1 s '
          f'{lin.spectral_abscissa()[lin.times >= 1].max():.3g}')

    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for i in range(2):
        ax.plot(resp.time, resp.outputs[pid_loop.output_labels.index(
            f'e[{i}]')], label=f'e[{i}] (PID)')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('tracking error (rad)')
    ax.set_title('PID loop (Kp = 100, Ki = 50, Kd = 20): tracking errors')
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = os.path.join(args.out, 'own_blocks.png')
    fig.savefig(path, dpi=100)
    print(f'wrote {path}')
    return rows


if __name__ == '__main__':
    # Run the blocks of the importable module ``own_blocks`` (this file,
    # imported by name), not of ``__main__``: nfblocks keeps a compiled loop
    # in its disk cache only when another process can import its kernels by
    # name, so a script's own kernels would be compiled anew on every run.
    import own_blocks
    own_blocks.main()
