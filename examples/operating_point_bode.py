"""
The arm at a hanging equilibrium, and the Bode plot of the CT-PD loop
=====================================================================

1. ``control.find_operating_point`` finds the hanging equilibrium of the
   two-link arm with zero torque (q = [-pi/2, 0]: angles are measured from
   the horizontal); :func:`nfblocks.linearize_at` linearizes the plant
   there analytically (compared with ``control.linearize``).  Without
   friction the hanging arm is a lossless double pendulum: its poles are on
   the imaginary axis.
2. The CT-PD loop holding the arm at that posture (constant reference) is
   linearized at its own operating point: its poles are the roots of
   s^2 + Kv s + Kp, twice, and the transfer from the disturbance torque
   ``tau_d`` to the joint angles is ``-M(q)^-1 / (s^2 + Kv s + Kp)``.
   Bode plot for Kp = 100 and 400 (Kv = 20), exact and perturbed payload
   (true m2 = 0.8 kg against the nominal 1 kg).

It prints the equilibrium, the plant's poles and their difference from
``control.linearize``, and for each CT-PD loop its equilibrium, poles and
DC gain from ``tau_d`` to ``q``; it writes ``ctpd_bode.png`` into the
output folder::

    python examples/operating_point_bode.py [--out DIR]

``--out`` defaults to the current folder (the figure of
docs/linearization.md is made with ``--out docs/img``).
"""

import argparse
import os

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt                         # noqa: E402
import numpy as np                                      # noqa: E402
import control as ct                                    # noqa: E402

import nfblocks as nfb                                  # noqa: E402
from nfblocks.analysis import linearize_at              # noqa: E402

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().partition('\n')[0])
    ap.add_argument('--out', default='.',
                    help='folder for ctpd_bode.png (default: the current one)')
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)

    arm = nfb.TwoLinkArm()
    plant = nfb.arm_plant(arm)
    # zero torque and disturbance held fixed; search over the state
    op = ct.find_operating_point(plant, [-1.0, 0.5, 0.0, 0.0], np.zeros(4))
    q_eq = op.states[:2]
    print(f"hanging equilibrium: q = {np.round(q_eq, 10)} rad "
          f"(success: {op.result.success})")
    lin = linearize_at(plant, op)
    ref = ct.linearize(plant, op)
    err = max(np.abs(a - b).max() for a, b in
              zip((lin.A, lin.B), (ref.A, ref.B)))
    print(f"plant linearization ({lin.method}): poles "
          f"{np.round(np.linalg.eigvals(lin.A), 4)}; max difference from "
          f"control.linearize (one-sided, eps 1e-6) {err:.1e}")

    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), sharex=True)
    omega = np.logspace(-0.5, 2.5, 400)
    styles = {100.0: '-', 400.0: '--'}

    def bode(col, G, i, j, **kw):
        h = ct.frequency_response(G, omega).complex[i, j]
        axes[0, col].loglog(omega, np.abs(h), **kw)
        axes[1, col].semilogx(omega, np.degrees(np.unwrap(np.angle(h))),
                              **kw)

    for true_m2, colour in ((1.0, 'tab:blue'), (0.8, 'tab:orange')):
        for Kp in (100.0, 400.0):
            true = arm.replace(m2=true_m2)
            loop = nfb.closed_loop(
                nfb.arm_plant(true), nfb.ctpd_controller(arm, Kp, 20.0),
                nfb.sinusoid_reference(amplitude=0.0, offset=q_eq),
                name='ctpd_hold')
            opl = ct.find_operating_point(loop, op.states, np.zeros(2))
            L = linearize_at(loop, opl)
            poles = np.linalg.eigvals(L.A)
            G = L[['q[0]', 'q[1]'], ['tau_d[0]', 'tau_d[1]']]
            want = -np.linalg.inv(arm.inertia(q_eq)) / Kp
            print(f"CT-PD Kp = {Kp:g}, true m2 = {true_m2:g}: equilibrium q "
                  f"= {np.round(opl.states[:2], 5)}, poles "
                  f"{np.round(np.sort_complex(poles), 4)}; "
                  f"DC gain tau_d -> q {np.round(ct.dcgain(G), 5).tolist()}"
                  + (f" (= -M^-1/Kp: "
                     f"{np.round(want, 5).tolist()})"
                     if true_m2 == 1.0 else ''))
            for col in (0, 1):
                bode(col, G, col, col, ls=styles[Kp], color=colour,
                     label=f'Kp={Kp:g}, true m2={true_m2:g}')
    # the plant itself at the equilibrium: a lossless double pendulum
    Gp = lin[['q[0]', 'q[1]'], ['tau[0]', 'tau[1]']]
    bode(2, Gp, 1, 1, color='k', lw=1)
    titles = ('CT-PD loop: tau_d[0] -> q[0]', 'CT-PD loop: tau_d[1] -> q[1]',
              'open-loop plant: tau[1] -> q[1]')
    for col, title in enumerate(titles):
        axes[0, col].set_title(title, fontsize=9)
        axes[1, col].set_xlabel('omega (rad/s)')
        for row in (0, 1):
            axes[row, col].grid(True, which='both', alpha=0.3)
    axes[0, 0].set_ylabel('|G| (rad / N m)')
    axes[1, 0].set_ylabel('phase (deg)')
    axes[0, 0].legend(fontsize=8)
    fig.suptitle('Bode plots at the hanging equilibrium q = [-pi/2, 0]: '
                 'CT-PD (nominal model m2 = 1, Kv = 20) and the bare plant '
                 '(no friction)', fontsize=10)
    fig.tight_layout()
    path = os.path.join(args.out, 'ctpd_bode.png')
    fig.savefig(path, dpi=110)
    print(f"wrote {os.path.relpath(path)}")


if __name__ == '__main__':
    main()
