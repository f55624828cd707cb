"""Hand-written baseline: the paper's NFN loop as one numpy function.

Scenario 1 of the paper (eqs. 11, 14, 17, 19, 24; section 6): two-link arm, reference
``q_d = [sin t, cos t]``, filtered error with ``Lambda = 5``, the NFN
estimate of eq. (19) with first-order sigmoid terms and weight hopping
(eq. 31), control
``tau = fhat + Kv r`` (v = 0, tau_d = 0).  No blocks, no python-control: the
speed a user gets writing the loop by hand, the reference point of
benchmarks/closed_loop.py.

The state is ordered as nfblocks' closed loop orders it: ``q[0], q[1],
dq[0], dq[1]``, then the weights ``W[i, l, k]`` in C order of (n, L, m).
The numbers (arm, gains, centres, hopping bound) are read from the blocks of
a loop by `settings_from_loop`, so the baseline always runs the same case as
the diagram; the math is written out here.

Run alone, it checks itself against the diagram and times itself:

    python benchmarks/baseline_nfn.py [--horizon 30]

prints, for both hand-written variants and for ``nfblocks.simulate`` on
the scheduled backend (same solver, tolerances and grid), the wall time,
the right-hand-side evaluations, microseconds per evaluation and the
largest state deviation from the diagram's run, plus the largest
difference of the bare right-hand sides at 50 states of that run.
"""

import numpy as np


def settings_from_loop(loop):
    """The keyword arguments of `make_rhs` for an nfblocks NFN loop."""
    from nfblocks.blocks.nfn import nfn_model
    from nfblocks.blocks.plant import plant_model
    blocks = {s.name: s for s in loop.syslist}
    arm = plant_model(blocks['plant'])(0.0)
    Lam = np.asarray(blocks['error'].params['Lambda'])
    Kv = np.asarray(blocks['torque'].params['Kv'])
    for name, mat in (('Lambda', Lam), ('Kv', Kv)):
        if not np.allclose(mat, np.diag(np.diag(mat))):
            raise ValueError(f"the baseline needs a diagonal {name}")
    nfn = nfn_model(blocks['nfn'])
    if nfn.modification != 'hopping' or not nfn.terms.is_first_order:
        raise ValueError("the baseline is the first-order NFN with hopping")
    return dict(m1=arm.m1, m2=arm.m2, a1=arm.a1, a2=arm.a2, g=arm.g,
                Lambda=np.diag(Lam).copy(), Kv=np.diag(Kv).copy(),
                centres=np.array(nfn.centres), Df=np.array(nfn.Df),
                sigmoid=nfn.terms.sigmoid, bound=np.array(nfn.bound),
                kappa=nfn.kappa)

CENTRES = [[-35.0, -15.0, 30.0, 75.0, 100.0],
           [10.0, 20.0, 75.0, 110.0, 170.0]]


def make_rhs(m1=1.0, m2=1.0, a1=1.0, a2=1.0, g=9.8, Lambda=5.0, Kv=20.0,
             centres=CENTRES, Df=(1.8, 1.5), sigmoid=(0.5, 0.4, 0.3),
             bound=2000.0, kappa=10.0):
    """Return ``rhs(t, x)`` of the closed loop (104 states for n = 2)."""
    Xf = np.array(centres, dtype=float)                  # (n, m)
    n, m = Xf.shape
    L = 5 * n
    Df = np.asarray(Df, dtype=float)
    a, beta, gamma = sigmoid
    XX = (Xf * Xf).sum(axis=1)                           # Xf_i Xf_i^T
    Xf3 = Xf[:, None, :]                                 # (n, 1, m)
    hop_scale = (Df / XX)[:, None]
    Mb = (np.zeros(n) + bound)[:, None]
    Lambda = np.zeros(n) + Lambda
    Kv = np.zeros(n) + Kv
    # inertia / bias constants of the two-link arm (eq. 11, section 6)
    c11 = (m1 + m2) * a1 ** 2 + m2 * a2 ** 2
    c12 = m2 * a2 ** 2
    h0 = m2 * a1 * a2
    g1 = (m1 + m2) * g * a1
    g2 = m2 * g * a2
    nW = n * L * m

    def rhs(t, x):
        q1, q2, dq1, dq2 = x[0], x[1], x[2], x[3]
        W = x[4:].reshape(n, L, m)
        # reference and filtered error (eqs. 12-17)
        st, ct_ = np.sin(t), np.cos(t)
        e = np.array([st - q1, ct_ - q2])
        de = np.array([ct_ - dq1, -st - dq2])
        r = de + Lambda * e
        z1 = np.array([-st, -ct_]) + Lambda * de
        z2 = np.array([ct_, -st]) + Lambda * e
        q = x[0:2]
        xin = np.concatenate((z1, z2, np.sin(q), np.cos(q), x[2:4]))
        # first-order sigmoid terms (eq. 7) and the NFN estimate (eq. 19)
        s = a / (1.0 + np.exp(-beta * xin)) - gamma      # (L,)
        p = (W * Xf3).sum(axis=2)                        # p_il = Xf_i . W_il
        fhat = p @ s
        tau = fhat + Kv * r
        # plant (eq. 11, the typo of its sign corrected): ddq = M^-1 (tau - N)
        s2, c2 = np.sin(q2), np.cos(q2)
        c12q = np.cos(q1 + q2)
        M11 = c11 + 2.0 * h0 * c2
        M12 = c12 + h0 * c2
        N1 = -h0 * (2.0 * dq1 * dq2 + dq2 * dq2) * s2 + g1 * np.cos(q1) \
            + g2 * c12q
        N2 = h0 * dq1 * dq1 * s2 + g2 * c12q
        b1, b2 = tau[0] - N1, tau[1] - N2
        det = M11 * c12 - M12 * M12
        ddq1 = (c12 * b1 - M12 * b2) / det
        ddq2 = (M11 * b2 - M12 * b1) / det
        # adaptation with weight hopping (eqs. 24, 31)
        rs = (Df * r)[:, None] * s[None, :]              # d_fi r_i s_l
        dW = rs[:, :, None] * Xf3
        dp = XX[:, None] * rs                            # Xf_i . plain dW_il
        active = (np.abs(p) >= Mb) & (np.sign(p) * dp > 0)
        if active.any():
            rn = np.sqrt(r @ r)
            hop = np.where(active, kappa * rn * p, 0.0) * hop_scale
            dW = dW - hop[:, :, None] * Xf3
        out = np.empty(4 + nW)
        out[0] = dq1
        out[1] = dq2
        out[2] = ddq1
        out[3] = ddq2
        out[4:] = dW.reshape(-1)
        return out

    return rhs


def make_rhs_tuned(m1=1.0, m2=1.0, a1=1.0, a2=1.0, g=9.8, Lambda=5.0,
                   Kv=20.0, centres=CENTRES, Df=(1.8, 1.5),
                   sigmoid=(0.5, 0.4, 0.3), bound=2000.0, kappa=10.0):
    """The same rhs written for speed (n = 2 only): Python-float scalars
    for the arm, reference and error, in-place numpy for the 10 sigmoid
    terms and the 100 weights, the hop only evaluated when some
    ``|p_il|`` reaches the bound.  The best a careful hand gets from numpy
    without compiling; the diagram is also compared with this."""
    import math
    Xf = np.array(centres, dtype=float)
    n, m = Xf.shape
    if n != 2:
        raise ValueError("make_rhs_tuned is written for n = 2")
    L = 5 * n
    shape, nL = (n, L, m), (n, L)
    Df = np.asarray(Df, dtype=float)
    Df1, Df2 = Df.tolist()
    a, beta, gamma = sigmoid
    hb, ha = 0.5 * beta, 0.5 * a
    XX = (Xf * Xf).sum(axis=1)
    XfT = np.ascontiguousarray(Xf[:, :, None])
    Xf3 = Xf[:, None, :]
    XXDf = XX * Df
    Mb = (np.zeros(n) + bound)[:, None]
    bmin = float(Mb.min())
    hop_scale = (Df / XX)[:, None]
    c11 = (m1 + m2) * a1 ** 2 + m2 * a2 ** 2
    c12 = m2 * a2 ** 2
    h0 = m2 * a1 * a2
    g1 = (m1 + m2) * g * a1
    g2 = m2 * g * a2
    lam1, lam2 = (np.zeros(n) + Lambda).tolist()
    Kv1, Kv2 = (np.zeros(n) + Kv).tolist()
    sin, cos, tanh, matmul = math.sin, math.cos, np.tanh, np.matmul
    nx = 4 + n * L * m

    def rhs(t, x):
        q1, q2, dq1, dq2 = x[:4].tolist()
        st, ct_ = sin(t), cos(t)
        e1, e2 = st - q1, ct_ - q2
        de1, de2 = ct_ - dq1, -st - dq2
        r1, r2 = de1 + lam1 * e1, de2 + lam2 * e2
        s = np.array((-st + lam1 * de1, -ct_ + lam2 * de2, ct_ + lam1 * e1,
                      -st + lam2 * e2, sin(q1), sin(q2), cos(q1), cos(q2),
                      dq1, dq2))
        s *= hb
        tanh(s, out=s)
        s += 1.0
        s *= ha
        s -= gamma
        p = matmul(x[4:].reshape(shape), XfT).reshape(nL)
        f1, f2 = (p @ s).tolist()
        tau1, tau2 = f1 + Kv1 * r1, f2 + Kv2 * r2
        s2, c2 = sin(q2), cos(q2)
        c12q = cos(q1 + q2)
        M11 = c11 + 2.0 * h0 * c2
        M12 = c12 + h0 * c2
        N1 = -h0 * (2.0 * dq1 * dq2 + dq2 * dq2) * s2 + g1 * cos(q1) \
            + g2 * c12q
        N2 = h0 * dq1 * dq1 * s2 + g2 * c12q
        b1, b2 = tau1 - N1, tau2 - N2
        det = M11 * c12 - M12 * M12
        out = np.empty(nx)
        out[0], out[1] = dq1, dq2
        out[2] = (c12 * b1 - M12 * b2) / det
        out[3] = (M11 * b2 - M12 * b1) / det
        rs = np.multiply.outer(np.array((Df1 * r1, Df2 * r2)), s)
        dW = rs[:, :, None] * Xf3
        if np.abs(p).max() >= bmin:
            r = np.array((r1, r2))
            dp = (XXDf * r)[:, None] * s[None, :]
            active = (np.abs(p) >= Mb) & (np.sign(p) * dp > 0)
            if active.any():
                rn = math.sqrt(r1 * r1 + r2 * r2)
                hop = np.where(active, kappa * rn * p, 0.0) * hop_scale
                dW = dW - hop[:, :, None] * Xf3
        out[4:] = dW.reshape(-1)
        return out

    return rhs


def main(argv=None):
    """Check the baselines against the diagram and print their timings."""
    import argparse
    import time

    import scipy.integrate

    import nfblocks as nfb
    from nfblocks.engine import scheduled

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--horizon', type=float, default=30.0,
                    help='simulated seconds (default 30, the paper\'s)')
    args = ap.parse_args(argv)
    scen = nfb.scenarios.build(1, 'nfn', T=args.horizon)
    loop, T, X0 = scen.system, scen.timepts, scen.X0
    tol = dict(rtol=1e-7, atol=1e-9)
    nfb.simulate(loop, T[:3], scen.U, X0, backend='scheduled')  # warm up
    t0 = time.perf_counter()
    ref = nfb.simulate(loop, T, scen.U, X0, backend='scheduled', **tol)
    rows = [('nfblocks.simulate [scheduled]', time.perf_counter() - t0,
             ref.nfev, 0.0)]
    diagram = scheduled.compile_interconnect(loop)
    u0 = np.zeros(loop.ninputs)
    settings = settings_from_loop(loop)
    pts = np.linspace(0, T.size - 1, 50).astype(int)
    rhs_dev = 0.0
    for label, maker in (('hand-written numpy + solve_ivp', make_rhs),
                         ('hand-tuned numpy + solve_ivp', make_rhs_tuned)):
        rhs = maker(**settings)
        for k in pts:
            x = np.ascontiguousarray(ref.states[:, k])
            want = diagram.fast_rhs(float(T[k]), x, u0)
            rhs_dev = max(rhs_dev, float(np.max(np.abs(
                rhs(float(T[k]), x) - want)) / max(1.0, np.max(
                    np.abs(want)))))
        count = [0]

        def fun(t, x, rhs=rhs):
            count[0] += 1
            return rhs(t, x)
        t0 = time.perf_counter()
        sol = scipy.integrate.solve_ivp(fun, (T[0], T[-1]), X0, t_eval=T,
                                        method='RK45', **tol)
        wall = time.perf_counter() - t0
        dev = float(np.max(np.abs(sol.y - ref.states))
                    / max(1.0, np.max(np.abs(ref.states))))
        rows.append((label, wall, count[0], dev))
    print(f"Scenario 1, NFN, {args.horizon:g} s, RK45 rtol 1e-7 atol 1e-9")
    print(f"{'path':34s} {'wall s':>7s} {'rhs evals':>9s} {'us/eval':>8s} "
          f"{'vs first':>8s} {'states vs diagram':>17s}")
    for label, wall, nfev, dev in rows:
        print(f"{label:34s} {wall:7.3f} {nfev:9d} {1e6 * wall / nfev:8.1f} "
              f"{wall / rows[0][1]:8.2f} {dev:17.1e}")
    print(f"largest relative difference of the bare right-hand sides at "
          f"{pts.size} states of the run: {rhs_dev:.1e}")
    return rows, rhs_dev


if __name__ == '__main__':
    main()
