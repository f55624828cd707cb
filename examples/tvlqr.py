"""
Time-varying LQR on the plant's linearization along q_d
=======================================================

The nominal trajectory is the paper's ``q_d(t) = [sin t, cos t]`` with the
torque that produces it, ``u_d = M(q_d) ddq_d + Vm dq_d + G`` (the arm's
inverse dynamics).  :func:`nfblocks.linearize_along` gives the plant's
``A(t) = d f/d x`` and ``B(t) = d f/d tau`` along ``(q_d, dq_d, u_d)``
(analytic); the Riccati differential equation ::

    -dP/dt = A^T P + P A - P B R^-1 B^T P + Q,   P(T) = P_inf(T)

is integrated backwards, and the controller ``tau = u_d(t) - K(t) (x -
x_d(t))``, ``K = R^-1 B^T P``, runs on the nonlinear plant from the
paper's initial state ``q(0) = dq(0) = 0`` (1 rad off on joint 2).
Compared, on the same quadratic cost ``J = int dx^T Q dx + du^T R du dt``
(``du = tau - u_d``) and on the tracking MSE:

* plain PD, ``tau = Kp e + Kv de`` (Kp = 100, Kv = 20: the paper's gains);
* PD with the same feedforward, ``tau = u_d + Kp e + Kv de``;
* the TV-LQR.

It prints the linearization and Riccati timings, the range of the gains
K(t), and a table of J, the MSE per joint and the largest torque of each
controller; it writes ``tvlqr.png`` (the errors on a log scale and some
gains K(t)) into the output folder::

    python examples/tvlqr.py [--out DIR] [--horizon 10]

``--out`` defaults to the current folder (the figure of
docs/linearization.md is made with ``--out docs/img``).
"""

import argparse
import os
import time

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt                         # noqa: E402
import numpy as np                                      # noqa: E402
import scipy.integrate                                  # noqa: E402
import control as ct                                    # noqa: E402

import nfblocks as nfb                                  # noqa: E402
from nfblocks.analysis import linearize_along           # noqa: E402

N = 2
IN = [f'{b}[{i}]' for b in ('q', 'dq', 'qd', 'dqd', 'ddqd') for i in range(N)]
OUT = [f'tau[{i}]' for i in range(N)]

# LQR weights: angle errors (rad), rate errors (rad/s), torque (N m)
Q = np.diag([400.0, 400.0, 1.0, 1.0])
R = np.diag([1e-2, 1e-2])


def nominal(arm, ref, t):
    """States x_d (K, 4), torques u_d (K, 2) and ddq_d along q_d."""
    Y = np.array([ref.output(tk, [], []) for tk in t])
    qd, dqd, ddqd = Y[:, :N], Y[:, N:2 * N], Y[:, 2 * N:]
    ud = np.array([arm.inverse_dynamics(a, b, c)
                   for a, b, c in zip(qd, dqd, ddqd)])
    return np.hstack((qd, dqd)), ud


def riccati(lin, T):
    """Backward Riccati sweep on the stacked linearization; K on lin.times."""
    t = lin.times
    A, B = lin.A, lin.B[:, :, :N]                     # tau columns only
    Rinv = np.linalg.inv(R)

    def interp(M, s):
        k = min(max(np.searchsorted(t, s) - 1, 0), t.size - 2)
        w = (s - t[k]) / (t[k + 1] - t[k])
        return (1 - w) * M[k] + w * M[k + 1]

    def rhs(s, p):                                    # s = T - t
        P = p.reshape(4, 4)
        a, b = interp(A, T - s), interp(B, T - s)
        dP = a.T @ P + P @ a - P @ b @ Rinv @ b.T @ P + Q
        return dP.ravel()

    _, P_T, _ = ct.lqr(A[-1], B[-1], Q, R)            # terminal: P_inf(T)
    sol = scipy.integrate.solve_ivp(rhs, (0.0, T), P_T.ravel(),
                                    t_eval=T - t[::-1], rtol=1e-9,
                                    atol=1e-9)
    P = sol.y.T[::-1].reshape(-1, 4, 4)
    return np.einsum('ij,kjl,klm->kim', Rinv, B.transpose(0, 2, 1), P), P


def tvlqr_block(arm, t, K):
    """Static controller block: tau = u_d - K(t) (x - x_d)."""
    def out(tk, x, u, params):
        q, dq, qd, dqd, ddqd = u[:2], u[2:4], u[4:6], u[6:8], u[8:]
        k = min(max(np.searchsorted(t, tk) - 1, 0), t.size - 2)
        w = (tk - t[k]) / (t[k + 1] - t[k])
        Kt = (1 - w) * K[k] + w * K[k + 1]
        dx = np.concatenate((q - qd, dq - dqd))
        return arm.inverse_dynamics(qd, dqd, ddqd) - Kt @ dx
    return ct.nlsys(None, out, inputs=IN, outputs=OUT, name='tvlqr')


def pd_block(arm, Kp, Kv, feedforward):
    def out(tk, x, u, params):
        q, dq, qd, dqd, ddqd = u[:2], u[2:4], u[4:6], u[6:8], u[8:]
        tau = Kp * (qd - q) + Kv * (dqd - dq)
        if feedforward:
            tau = tau + arm.inverse_dynamics(qd, dqd, ddqd)
        return tau
    return ct.nlsys(None, out, inputs=IN, outputs=OUT,
                    name='pd_ff' if feedforward else 'pd')


def cost(resp, xd, ud):
    lab = resp.output_labels
    q = resp.outputs[[lab.index(f'q[{i}]') for i in range(N)]].T
    dq = resp.outputs[[lab.index(f'dq[{i}]') for i in range(N)]].T
    tau = resp.outputs[[lab.index(f'tau[{i}]') for i in range(N)]].T
    dx = np.hstack((q, dq)) - xd
    du = tau - ud
    integrand = np.einsum('ki,ij,kj->k', dx, Q, dx) + \
        np.einsum('ki,ij,kj->k', du, R, du)
    e = xd[:, :N] - q
    return (float(np.trapezoid(integrand, resp.time)),
            np.mean(e ** 2, axis=0), np.abs(tau).max(), e)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().partition('\n')[0])
    ap.add_argument('--out', default='.',
                    help='folder for tvlqr.png (default: the current one)')
    ap.add_argument('--horizon', type=float, default=10.0,
                    help='horizon (s), default 10')
    args = ap.parse_args(argv)
    if args.horizon <= 0.1:
        ap.error(f'--horizon must be above 0.1 s, got {args.horizon:g}')
    os.makedirs(args.out, exist_ok=True)
    T = args.horizon

    arm = nfb.TwoLinkArm()
    plant = nfb.arm_plant(arm)
    ref = nfb.sinusoid_reference()
    t = np.linspace(0.0, T, int(round(T / 0.01)) + 1)
    xd, ud = nominal(arm, ref, t)
    t0 = time.perf_counter()
    # the plant's inputs are tau and tau_d (zero along the nominal)
    lin = linearize_along(plant, (t, xd.T, np.hstack((ud, 0 * ud)).T))
    t_lin = time.perf_counter() - t0
    t0 = time.perf_counter()
    K, P = riccati(lin, T)
    t_ric = time.perf_counter() - t0
    print(f"plant linearized along q_d at {len(lin)} points in {t_lin:.2f} s "
          f"({lin.method}); Riccati sweep {t_ric:.2f} s; "
          f"K(t) ranges: Kq {K[:, :, :2].min():.1f}..{K[:, :, :2].max():.1f},"
          f" Kdq {K[:, :, 2:].min():.1f}..{K[:, :, 2:].max():.1f}")

    controllers = {
        'plain PD (Kp=100, Kv=20)': pd_block(arm, 100.0, 20.0, False),
        'PD + feedforward u_d': pd_block(arm, 100.0, 20.0, True),
        'TV-LQR on the linearization': tvlqr_block(arm, t, K),
    }
    results = {}
    for label, ctrl in controllers.items():
        loop = nfb.closed_loop(plant, ctrl, ref, name='loop')
        resp = nfb.simulate(loop, t)
        J, mse, taumax, e = cost(resp, xd, ud)
        results[label] = (J, mse, taumax, e)
    print(f"{'controller':<30} {'J':>10} {'MSE e1':>10} {'MSE e2':>10} "
          f"{'max|tau|':>9}")
    for label, (J, mse, taumax, _) in results.items():
        print(f"{label:<30} {J:10.4g} {mse[0]:10.3e} {mse[1]:10.3e} "
              f"{taumax:9.1f}")
    base = results['PD + feedforward u_d'][0]
    lqr = results['TV-LQR on the linearization'][0]
    print(f"TV-LQR cost / PD+feedforward cost = {lqr / base:.3f}; "
          f"/ plain PD = {lqr / results['plain PD (Kp=100, Kv=20)'][0]:.4f}")

    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for label, (J, mse, _, e) in results.items():
        for i in range(2):
            axes[i].plot(t, np.abs(e[:, i]) + 1e-12, lw=1,
                         label=f'{label}: J = {J:.3g}')
    for i in range(2):
        axes[i].set_yscale('log')
        axes[i].set_ylabel(f'|e[{i}]| (rad)')
        axes[i].grid(True, which='both', alpha=0.3)
    axes[0].legend(fontsize=8)
    for i, j, name in ((0, 0, 'K[0, q0]'), (1, 1, 'K[1, q1]'),
                       (0, 2, 'K[0, dq0]'), (1, 3, 'K[1, dq1]'),
                       (0, 1, 'K[0, q1]')):
        axes[2].plot(t, K[:, i, j], lw=1, label=name)
    axes[2].set_ylabel('TV-LQR gain')
    axes[2].set_xlabel('t (s)')
    axes[2].legend(fontsize=8, ncol=3)
    axes[2].grid(True, alpha=0.3)
    fig.suptitle('Time-varying LQR from the linearization along q_d '
                 f"(Q = diag({', '.join(f'{v:g}' for v in np.diag(Q))}), "
                 f'R = {R[0, 0]:g} I)',
                 fontsize=10)
    fig.tight_layout()
    path = os.path.join(args.out, 'tvlqr.png')
    fig.savefig(path, dpi=110)
    print(f"wrote {os.path.relpath(path)}")


if __name__ == '__main__':
    main()
