"""Compiled (numba) simulation of loops made only of bundled blocks.

An optional path (the ``fast`` extra: ``pip install nfblocks[fast]``, which
pulls in numba).  `compile_loop` recognises each block of an interconnect
as one of the kinds below, builds a numba kernel for it from the block's own
design data, checks every kernel against the block's Python functions at a
few random points, and generates one compiled right-hand side in the order
of `nfblocks.engine.scheduled`'s schedule.  `CompiledLoop.simulate` integrates it
with a compiled copy of scipy's RK45 (the same tableau, initial step
selection, step-size control and dense output as
``scipy.integrate.solve_ivp(method='RK45')``), restarting at the blocks'
breakpoints as `nfblocks.simulate` does, so the results equal
`nfblocks.simulate`'s to round-off.

Kinds compiled:

==========================  ==============================================
block                       recognised by
==========================  ==============================================
`arm_plant` (two-link)      ``sys.model`` a `TwoLinkArm` without friction,
                            ``sys.model_at``, ``sys.breakpoints``
`sinusoid_reference`        ``sys.sinusoid`` (amplitude, omega, phase,
                            offset), else its ``trajectory``'s closure
`filtered_error`            ``sys.Lambda``, 5n inputs, 8n outputs
`torque_sum`                ``sys.Kv``, 2n or 3n inputs, n outputs
`nfn_estimator`             ``sys.model`` an `NFN`, ideal law or hopping
`nn_estimator`              ``sys.model`` a `OneLayerNN`
`ctpd_controller`           ``sys.model`` a `TwoLinkArm`, ``sys.Kp``,
                            ``sys.Kv``
`robust_term`               ``sys.kind`` ('linear', 'sign'; 'tanh' with
                            ``sys.width``), ``sys.gain``
`disturbance`               ``sys.signal`` made of `Constant`, `Sinusoid`,
                            `Window` and sums of them
`control.StateSpace`        its A, B, C, D (summing junctions, gains, ...)
==========================  ==============================================

Any other block (or a kernel that disagrees with its block) makes
`compile_loop` return None with a one-line `CompileWarning`; the loop is then
simulated by `nfblocks.simulate` as before.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

try:                                       # the optional 'fast' extra
    import numba
    from numba import njit
except ImportError:                        # pragma: no cover - no numba
    numba = njit = None

from . import scheduled as fastsim
from . import graph as _graph

__all__ = ['available', 'compile_loop', 'CompiledLoop', 'CompileWarning']


class CompileWarning(UserWarning):
    """The loop cannot be compiled; the Python path is used."""


class _NotCompilable(Exception):
    pass


def available():
    """True when numba is installed (the ``fast`` extra)."""
    return numba is not None


# ---------------------------------------------------------------------------
# Block kernels: out(t, x, u, y) and upd(t, x, u, dx) write into y / dx
# ---------------------------------------------------------------------------

def _statespace_kernels(sys):
    A = np.ascontiguousarray(sys.A, dtype=float)
    B = np.ascontiguousarray(sys.B, dtype=float)
    C = np.ascontiguousarray(sys.C, dtype=float)
    D = np.ascontiguousarray(sys.D, dtype=float)
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]

    @njit(cache=False)
    def out(t, x, u, y):
        for i in range(ny):
            acc = 0.0
            for j in range(nx):
                acc += C[i, j] * x[j]
            for j in range(nu):
                acc += D[i, j] * u[j]
            y[i] = acc

    @njit(cache=False)
    def upd(t, x, u, dx):
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                acc += A[i, j] * x[j]
            for j in range(nu):
                acc += B[i, j] * u[j]
            dx[i] = acc
    return out, (upd if nx else None)


def _plant_kernels(sys):
    from ..models.arm import TwoLinkArm
    model = getattr(sys, 'model', None)
    model_at = getattr(sys, 'model_at', None)
    if not isinstance(model, TwoLinkArm) or model_at is None or \
            sys.nstates != 4 or sys.ninputs != 4 or sys.noutputs != 4:
        raise _NotCompilable
    times = tuple(float(b) for b in (getattr(sys, 'breakpoints', ()) or ()))
    models = [model_at(-math.inf)] + [model_at(b) for b in times]
    if any(not isinstance(m, TwoLinkArm) or m.friction_model is not None
           for m in models):
        raise _NotCompilable
    TB = np.array(times if times else [math.inf])
    PAR = np.array([[m.m1, m.m2, m.a1, m.a2, m.g] for m in models])
    nb = len(times)

    @njit(cache=False)
    def out(t, x, u, y):
        for i in range(4):
            y[i] = x[i]

    @njit(cache=False)
    def upd(t, x, u, dx):
        k = 0
        while k < nb and TB[k] <= t:          # bisect_right(times, t)
            k += 1
        m1, m2, a1, a2, g = PAR[k, 0], PAR[k, 1], PAR[k, 2], PAR[k, 3], \
            PAR[k, 4]
        q1, q2, dq1, dq2 = x[0], x[1], x[2], x[3]
        t1 = u[0] - u[2]
        t2 = u[1] - u[3]
        c2, s2 = math.cos(q2), math.sin(q2)
        c1, c12 = math.cos(q1), math.cos(q1 + q2)
        h = m2 * a1 * a2
        M11 = (m1 + m2) * a1 * a1 + m2 * a2 * a2 + 2 * h * c2
        M12 = m2 * a2 * a2 + h * c2
        M22 = m2 * a2 * a2
        N1 = -h * (2 * dq1 * dq2 + dq2 * dq2) * s2 \
            + (m1 + m2) * g * a1 * c1 + m2 * g * a2 * c12
        N2 = h * dq1 * dq1 * s2 + m2 * g * a2 * c12
        b1, b2 = t1 - N1, t2 - N2
        det = M11 * M22 - M12 * M12
        dx[0] = dq1
        dx[1] = dq2
        dx[2] = (M22 * b1 - M12 * b2) / det
        dx[3] = (M11 * b2 - M12 * b1) / det
    return out, upd


def _sinusoid_from_closure(fun):
    # sinusoid_reference without the ``sinusoid`` attribute: read its
    # trajectory's closure (A, w, p, c); the kernel check guards the guess
    code = getattr(fun, '__code__', None)
    if code is None or not fun.__closure__:
        return None
    cells = dict(zip(code.co_freevars, fun.__closure__))
    try:
        return {'amplitude': cells['A'].cell_contents,
                'omega': cells['w'].cell_contents,
                'phase': cells['p'].cell_contents,
                'offset': cells['c'].cell_contents}
    except (KeyError, ValueError):
        return None


def _sinusoid_kernels(sys):
    data = getattr(sys, 'sinusoid', None)
    if data is None:
        data = _sinusoid_from_closure(getattr(sys, 'trajectory', None))
    if not isinstance(data, dict) or sys.ninputs or sys.nstates:
        raise _NotCompilable
    A = np.array(data['amplitude'], dtype=float).reshape(-1)
    w = np.array(data['omega'], dtype=float).reshape(-1)
    p = np.array(data['phase'], dtype=float).reshape(-1)
    c = np.array(data['offset'], dtype=float).reshape(-1)
    n = A.size
    if sys.noutputs != 3 * n:
        raise _NotCompilable
    Aw, mAww = A * w, -A * w * w

    @njit(cache=False)
    def out(t, x, u, y):
        for j in range(n):
            ph = w[j] * t + p[j]
            s = math.sin(ph)
            y[j] = A[j] * s + c[j]
            y[n + j] = Aw[j] * math.cos(ph)
            y[2 * n + j] = mAww[j] * s
    return out, None


def _error_kernels(sys):
    L = getattr(sys, 'Lambda', None)
    if L is None or sys.nstates:
        raise _NotCompilable
    L = np.asarray(L, dtype=float)
    n = L.shape[0]
    if L.shape != (n, n) or sys.ninputs != 5 * n or sys.noutputs != 8 * n:
        raise _NotCompilable
    I, Z = np.eye(n), np.zeros((n, n))
    # rows: e, de, r, z1, z2, (sin q), (cos q), dq; columns q dq qd dqd ddqd
    D0 = np.ascontiguousarray(np.block([
        [-I, Z, I, Z, Z], [Z, -I, Z, I, Z], [-L, -I, L, I, Z],
        [Z, -L, Z, L, I], [-L, Z, L, I, Z], [Z, Z, Z, Z, Z],
        [Z, Z, Z, Z, Z], [Z, I, Z, Z, Z]]))
    ny, nu = D0.shape

    @njit(cache=False)
    def out(t, x, u, y):
        for i in range(ny):
            acc = 0.0
            for j in range(nu):
                acc += D0[i, j] * u[j]
            y[i] = acc
        for j in range(n):
            y[5 * n + j] = math.sin(u[j])
            y[6 * n + j] = math.cos(u[j])
    return out, None


def _torque_kernels(sys):
    K = getattr(sys, 'Kv', None)
    if K is None or sys.nstates:
        raise _NotCompilable
    K = np.asarray(K, dtype=float)
    n = K.shape[0]
    if K.shape != (n, n) or sys.noutputs != n or \
            sys.ninputs not in (2 * n, 3 * n):
        raise _NotCompilable
    parts = [np.eye(n), K] + ([-np.eye(n)] if sys.ninputs == 3 * n else [])
    D = np.ascontiguousarray(np.hstack(parts))
    nu = D.shape[1]

    @njit(cache=False)
    def out(t, x, u, y):
        for i in range(n):
            acc = 0.0
            for j in range(nu):
                acc += D[i, j] * u[j]
            y[i] = acc
    return out, None


def _terms_kernel(terms):
    a, beta, gamma = terms.sigmoid
    hb, ha = 0.5 * float(beta), 0.5 * float(a)
    gamma = float(gamma)
    N, L = terms.ninputs, terms.nterms
    E = np.ascontiguousarray(terms.exponent_matrix, dtype=np.int64)
    if terms.is_first_order:
        gather = np.ascontiguousarray(np.argmax(E, axis=1), dtype=np.int64)

        @njit(cache=False)
        def sfun(xin, s):
            for l in range(L):
                s[l] = ha * (1.0 + math.tanh(hb * xin[gather[l]])) - gamma
        return sfun

    @njit(cache=False)
    def sfun(xin, s):
        phi = np.empty(N)
        for j in range(N):
            phi[j] = ha * (1.0 + math.tanh(hb * xin[j])) - gamma
        for l in range(L):
            acc = 1.0
            for j in range(N):
                e = E[l, j]
                if e > 0:
                    acc *= phi[j] ** e
            s[l] = acc
    return sfun


def _nfn_kernels(sys):
    from ..blocks.nfn import NFN
    model = getattr(sys, 'model', None)
    if not isinstance(model, NFN) or \
            model.modification not in (None, 'hopping'):
        raise _NotCompilable
    n, L, m = model.shape
    nx = model.nx
    if sys.ninputs != nx + n or sys.noutputs != n or \
            sys.nstates != n * L * m:
        raise _NotCompilable
    Xf = np.ascontiguousarray(model.centres, dtype=float)
    Df = np.array(model.Df, dtype=float)
    XX = (Xf * Xf).sum(axis=1)
    hop = model.modification == 'hopping'
    bound = np.array(model.bound if hop else np.zeros(n), dtype=float)
    kappa = float(model.kappa)
    sfun = _terms_kernel(model.terms)

    @njit(cache=False)
    def out(t, w, u, y):
        s = np.empty(L)
        sfun(u, s)
        for i in range(n):
            f = 0.0
            for l in range(L):
                base = (i * L + l) * m
                p = 0.0
                for k in range(m):
                    p += w[base + k] * Xf[i, k]
                f += p * s[l]
            y[i] = f

    @njit(cache=False)
    def upd(t, w, u, dw):
        s = np.empty(L)
        sfun(u, s)
        rn2 = 0.0
        for i in range(n):
            rn2 += u[nx + i] * u[nx + i]
        rn = math.sqrt(rn2)
        for i in range(n):
            g = Df[i] * u[nx + i]
            for l in range(L):
                base = (i * L + l) * m
                rs = g * s[l]
                hopc = 0.0
                if hop:
                    p = 0.0
                    for k in range(m):
                        p += w[base + k] * Xf[i, k]
                    dp = XX[i] * Df[i] * u[nx + i] * s[l]
                    if abs(p) >= bound[i] and ((p > 0.0 and dp > 0.0) or
                                               (p < 0.0 and dp < 0.0)):
                        hopc = kappa * rn * p * (Df[i] / XX[i])
                for k in range(m):
                    dw[base + k] = rs * Xf[i, k] - hopc * Xf[i, k]
    return out, upd


def _nn_kernels(sys):
    from ..blocks.nn import OneLayerNN
    model = getattr(sys, 'model', None)
    if not isinstance(model, OneLayerNN):
        raise _NotCompilable
    n, L, nx = model.n, model.L, model.nx
    if sys.ninputs != nx + n or sys.noutputs != n or sys.nstates != L * n:
        raise _NotCompilable
    F = np.array(model.F, dtype=float)
    sfun = _terms_kernel(model.terms)

    @njit(cache=False)
    def out(t, w, u, y):
        s = np.empty(L)
        sfun(u, s)
        for i in range(n):
            f = 0.0
            for l in range(L):
                f += s[l] * w[l * n + i]
            y[i] = f

    @njit(cache=False)
    def upd(t, w, u, dw):
        s = np.empty(L)
        sfun(u, s)
        for l in range(L):
            for i in range(n):
                dw[l * n + i] = s[l] * (F[i] * u[nx + i])
    return out, upd


def _robust_kernels(sys):
    kind, K = getattr(sys, 'kind', None), getattr(sys, 'gain', None)
    if kind not in ('linear', 'sign', 'tanh') or K is None or sys.nstates:
        raise _NotCompilable
    K = np.ascontiguousarray(K, dtype=float)
    n = K.shape[0]
    if K.shape != (n, n) or sys.ninputs != n or sys.noutputs != n:
        raise _NotCompilable
    k = np.diag(K).copy()
    if kind == 'linear':
        @njit(cache=False)
        def out(t, x, u, y):
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += K[i, j] * u[j]
                y[i] = -acc
    elif kind == 'sign':
        @njit(cache=False)
        def out(t, x, u, y):
            for i in range(n):
                y[i] = -k[i] * np.sign(u[i])
    else:
        width = getattr(sys, 'width', None)
        if width is None:
            raise _NotCompilable
        width = float(width)

        @njit(cache=False)
        def out(t, x, u, y):
            for i in range(n):
                y[i] = -k[i] * math.tanh(u[i] / width)
    return out, None


def _ctpd_kernels(sys):
    from ..models.arm import TwoLinkArm
    model = getattr(sys, 'model', None)
    Kp, Kv = getattr(sys, 'Kp', None), getattr(sys, 'Kv', None)
    if not isinstance(model, TwoLinkArm) or model.friction_model is not None \
            or Kp is None or Kv is None or sys.nstates or \
            sys.ninputs != 10 or sys.noutputs != 2:
        raise _NotCompilable
    Kp = np.ascontiguousarray(Kp, dtype=float)
    Kv = np.ascontiguousarray(Kv, dtype=float)
    m1, m2, a1, a2, g = model.m1, model.m2, model.a1, model.a2, model.g

    @njit(cache=False)
    def out(t, x, u, y):
        q1, q2, dq1, dq2 = u[0], u[1], u[2], u[3]
        e1, e2 = u[4] - q1, u[5] - q2
        de1, de2 = u[6] - dq1, u[7] - dq2
        acc1 = u[8] + (Kv[0, 0] * de1 + Kv[0, 1] * de2) \
            + (Kp[0, 0] * e1 + Kp[0, 1] * e2)
        acc2 = u[9] + (Kv[1, 0] * de1 + Kv[1, 1] * de2) \
            + (Kp[1, 0] * e1 + Kp[1, 1] * e2)
        c2, s2 = math.cos(q2), math.sin(q2)
        c1, c12 = math.cos(q1), math.cos(q1 + q2)
        h = m2 * a1 * a2
        M11 = (m1 + m2) * a1 * a1 + m2 * a2 * a2 + 2 * h * c2
        M12 = m2 * a2 * a2 + h * c2
        M22 = m2 * a2 * a2
        N1 = -h * (2 * dq1 * dq2 + dq2 * dq2) * s2 \
            + (m1 + m2) * g * a1 * c1 + m2 * g * a2 * c12
        N2 = h * dq1 * dq1 * s2 + m2 * g * a2 * c12
        y[0] = M11 * acc1 + M12 * acc2 + N1
        y[1] = M12 * acc1 + M22 * acc2 + N2
    return out, None


def _signal_atoms(sig, n, t_on=-math.inf, t_off=math.inf):
    """Flatten a disturbance Signal into windowed sinusoids (constants have
    amplitude 0): rows (t_on, t_off, amplitude[n], omega[n], phase[n],
    offset[n])."""
    from ..blocks.disturbances import Constant, Sinusoid, Window, SignalSum
    b = lambda v: np.broadcast_to(np.asarray(v, dtype=float), (n,))  # noqa
    if isinstance(sig, Constant):
        return [(t_on, t_off, b(0.0), b(0.0), b(0.0), b(sig.value))]
    if isinstance(sig, Sinusoid):
        return [(t_on, t_off, b(sig.amplitude), b(sig.omega), b(sig.phase),
                 b(sig.offset))]
    if isinstance(sig, Window):
        return _signal_atoms(sig.inner, n, max(t_on, sig.t_on),
                             min(t_off, sig.t_off))
    if isinstance(sig, SignalSum):
        return [a for term in sig.terms
                for a in _signal_atoms(term, n, t_on, t_off)]
    raise _NotCompilable


def _disturbance_kernels(sys):
    sig = getattr(sys, 'signal', None)
    if sig is None or sys.ninputs or sys.nstates:
        raise _NotCompilable
    n = sys.noutputs
    atoms = _signal_atoms(sig, n)
    na = len(atoms)
    TW = np.array([[a[0], a[1]] for a in atoms] or np.zeros((0, 2)))
    PAR = np.array([np.stack(a[2:]) for a in atoms] or np.zeros((0, 4, n)))

    @njit(cache=False)
    def out(t, x, u, y):
        for i in range(n):
            y[i] = 0.0
        for a in range(na):
            if TW[a, 0] <= t < TW[a, 1]:
                for i in range(n):
                    y[i] += PAR[a, 0, i] * math.sin(PAR[a, 1, i] * t
                                                    + PAR[a, 2, i]) \
                        + PAR[a, 3, i]
    return out, None


def _block_kernels(sys):
    from control.statesp import StateSpace
    if isinstance(sys, StateSpace) and _graph._standard_fcn_block(sys):
        return _statespace_kernels(sys)
    for maker in (_plant_kernels, _nfn_kernels, _nn_kernels,
                  _sinusoid_kernels, _error_kernels, _ctpd_kernels,
                  _torque_kernels, _robust_kernels, _disturbance_kernels):
        try:
            return maker(sys)
        except _NotCompilable:
            continue
    raise _NotCompilable(f"block {sys.name!r} is not a bundled block kind")


def _check_kernels(leaf, out, upd, rng):
    """Compare the kernels with the block's own functions."""
    sys = leaf.sys
    params = getattr(sys, '_current_params', {})
    for trial in range(4):
        scale = 1.0 if trial < 2 else 300.0       # large weights: hop branch
        x = rng.normal(size=leaf.nx) * scale
        u = rng.normal(size=leaf.ni)
        t = float(rng.uniform(0.0, 40.0))
        if out is not None and leaf.no:
            ref = np.asarray(sys._out(t, x, u), dtype=float).reshape(-1)
            y = np.empty(leaf.no)
            out(t, x, u, y)
            if not np.allclose(y, ref, rtol=1e-11, atol=1e-11 *
                               max(1.0, np.abs(ref).max(initial=0))):
                return False
        if upd is not None and leaf.nx:
            ref = np.asarray(sys.updfcn(t, x, u, params),
                             dtype=float).reshape(-1)
            dx = np.empty(leaf.nx)
            upd(t, x, u, dx)
            if not np.allclose(dx, ref, rtol=1e-11, atol=1e-11 *
                               max(1.0, np.abs(ref).max(initial=0))):
                return False
    return True


# ---------------------------------------------------------------------------
# Loop-level code generation
# ---------------------------------------------------------------------------

def _gather_lines(G, ZERO, dest, rows):
    """Scalar statements ws[dest + j] = sum_k G[row_j, k] ws[k]."""
    lines = []
    for j, row in enumerate(rows):
        cols = np.flatnonzero(G[row])
        terms = []
        for k in cols:
            if k == ZERO:
                continue
            g = float(G[row, k])
            terms.append(f'ws[{k}]' if g == 1.0 else f'({g!r}) * ws[{k}]')
        lines.append(f'ws[{dest + j}] = ' + (' + '.join(terms) or '0.0'))
    return lines


def _program(fast):
    g, cg = fast._graph, fast._cg
    NY, NU = g.NY, g.NU
    ZERO = NY + NU
    G = cg.G
    # workspace: sig (NY + NU + 1) then one input buffer per leaf
    ub, off = {}, NY + NU + 1
    for leaf in g.leaves:
        ub[leaf.index] = off
        off += leaf.ni
    return g, G, ZERO, ub, off


def _codegen(fast, kernels):
    g, G, ZERO, ub, nws = _program(fast)
    NY, NU = g.NY, g.NU
    ns = {'np': np, 'math': math}

    def xs(leaf):
        return f'x[{leaf.xs}:{leaf.xs + leaf.nx}]'

    def us(leaf):
        return f'ws[{ub[leaf.index]}:{ub[leaf.index] + leaf.ni}]'

    def body(steps, updates):
        lines = []
        if NU:
            lines.append(f'ws[{NY}:{NY + NU}] = u')
        for b, gather in steps:
            leaf = g.leaves[b]
            rows = range(leaf.ui, leaf.ui + leaf.ni)
            lines += _gather_lines(G, ZERO, ub[b], rows)
            ns[f'OUT{b}'] = kernels[b][0]
            lines.append(f'OUT{b}(t, {xs(leaf)}, {us(leaf)}, '
                         f'ws[{leaf.yo}:{leaf.yo + leaf.no}])')
        for b in updates or ():
            leaf = g.leaves[b]
            rows = range(leaf.ui, leaf.ui + leaf.ni)
            lines += _gather_lines(G, ZERO, ub[b], rows)
            ns[f'UPD{b}'] = kernels[b][1]
            lines.append(f'UPD{b}(t, {xs(leaf)}, {us(leaf)}, '
                         f'xd[{leaf.xs}:{leaf.xs + leaf.nx}])')
        return lines

    rhs_steps, updates, out_steps = fast._steps
    Cyd = fast._cg.Cyd
    out_lines = body(out_steps, None)
    for i in range(Cyd.shape[0]):
        terms = []
        for k in np.flatnonzero(Cyd[i]):
            gk = float(Cyd[i, k])
            terms.append(f'ws[{k}]' if gk == 1.0 else f'({gk!r}) * ws[{k}]')
        out_lines.append(f'y[{i}] = ' + (' + '.join(terms) or '0.0'))
    src = ('def rhs(t, x, u, ws, xd):\n    '
           + '\n    '.join(body(rhs_steps, updates) + ['return None'])
           + '\n\ndef out(t, x, u, ws, y):\n    '
           + '\n    '.join(out_lines + ['return None']) + '\n')
    exec(compile(src, '<nfblocks.engine.compiled>', 'exec'), ns)
    return njit(ns['rhs']), njit(ns['out']), nws, src


# ---------------------------------------------------------------------------
# Compiled RK45 (a copy of scipy.integrate.RK45 and solve_ivp's t_eval loop)
# ---------------------------------------------------------------------------

def _make_rk45(rhs):
    from scipy.integrate._ivp.rk import RK45
    A = np.ascontiguousarray(RK45.A, dtype=float)
    B = np.ascontiguousarray(RK45.B, dtype=float)
    C = np.ascontiguousarray(RK45.C, dtype=float)
    E = np.ascontiguousarray(RK45.E, dtype=float)
    P = np.ascontiguousarray(RK45.P, dtype=float)
    n_stages = int(RK45.n_stages)
    order = int(RK45.error_estimator_order)
    SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
    err_exp = -1.0 / (order + 1)
    npow = P.shape[1]

    @njit(cache=False)
    def rmsnorm(v):
        return math.sqrt(np.dot(v, v)) / v.size ** 0.5

    @njit(cache=False)
    def integrate(t0, tf, y0, u, ws, t_eval, rtol, atol, max_step, tcap):
        # tcap: the rhs sees min(t, tcap), the left limit at a breakpoint
        n = y0.size
        nfev = 0
        nt = t_eval.size
        Y = np.empty((n, nt))
        K = np.empty((n_stages + 1, n))
        y = y0.copy()
        f = np.empty(n)
        rhs(min(t0, tcap), y, u, ws, f)
        nfev += 1
        # select_initial_step
        interval = abs(tf - t0)
        if interval == 0.0:
            h_abs = 0.0
        else:
            scale = atol + np.abs(y) * rtol
            d0 = rmsnorm(y / scale)
            d1 = rmsnorm(f / scale)
            if d0 < 1e-5 or d1 < 1e-5:
                h0 = 1e-6
            else:
                h0 = 0.01 * d0 / d1
            h0 = min(h0, interval)
            y1 = y + h0 * f
            f1 = np.empty(n)
            rhs(min(t0 + h0, tcap), y1, u, ws, f1)
            nfev += 1
            d2 = rmsnorm((f1 - f) / scale) / h0
            if d1 <= 1e-15 and d2 <= 1e-15:
                h1 = max(1e-6, h0 * 1e-3)
            else:
                h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1))
            h_abs = min(100 * h0, h1, interval, max_step)
        t = t0
        ie = 0
        status = 1                      # 1 running, 0 finished, -1 failed
        ytmp = np.empty(n)
        y_new = np.empty(n)
        Q = np.empty((n, npow))
        if n == 0 or t == tf:
            status = 0
        while status == 1:
            min_step = 10 * abs(np.nextafter(t, np.inf) - t)
            if h_abs > max_step:
                h_abs = max_step
            elif h_abs < min_step:
                h_abs = min_step
            accepted = False
            rejected = False
            while not accepted:
                if h_abs < min_step:
                    status = -1
                    break
                h = h_abs
                t_new = t + h
                if t_new - tf > 0:
                    t_new = tf
                h = t_new - t
                h_abs = abs(h)
                # rk_step
                K[0] = f
                for s in range(1, n_stages):
                    for j in range(n):
                        acc = 0.0
                        for i in range(s):
                            acc += K[i, j] * A[s, i]
                        ytmp[j] = y[j] + acc * h
                    rhs(min(t + C[s] * h, tcap), ytmp, u, ws, K[s])
                    nfev += 1
                for j in range(n):
                    acc = 0.0
                    for i in range(n_stages):
                        acc += K[i, j] * B[i]
                    y_new[j] = y[j] + h * acc
                rhs(min(t + h, tcap), y_new, u, ws, K[n_stages])
                nfev += 1
                err2 = 0.0
                for j in range(n):
                    acc = 0.0
                    for i in range(n_stages + 1):
                        acc += K[i, j] * E[i]
                    sc = atol[j] + max(abs(y[j]), abs(y_new[j])) * rtol
                    v = acc * h / sc
                    err2 += v * v
                error_norm = math.sqrt(err2) / n ** 0.5
                if error_norm < 1:
                    if error_norm == 0:
                        factor = MAX_FACTOR
                    else:
                        factor = min(MAX_FACTOR,
                                     SAFETY * error_norm ** err_exp)
                    if rejected:
                        factor = min(1.0, factor)
                    h_abs *= factor
                    accepted = True
                else:
                    h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** err_exp)
                    rejected = True
            if status == -1:
                break
            t_old = t
            # t_eval points in (t_old, t_new] (searchsorted side='right')
            ie_new = ie
            while ie_new < nt and t_eval[ie_new] <= t_new:
                ie_new += 1
            if ie_new > ie:
                for j in range(n):
                    for c in range(npow):
                        acc = 0.0
                        for i in range(n_stages + 1):
                            acc += K[i, j] * P[i, c]
                        Q[j, c] = acc
                hh = t_new - t_old
                for q in range(ie, ie_new):
                    xx = (t_eval[q] - t_old) / hh
                    for j in range(n):
                        acc = 0.0
                        pw = 1.0
                        for c in range(npow):
                            pw *= xx
                            acc += Q[j, c] * pw
                        Y[j, q] = hh * acc + y[j]
                ie = ie_new
            t = t_new
            for j in range(n):
                y[j] = y_new[j]
            f[:] = K[n_stages]
            if t - tf >= 0:
                status = 0
        return Y[:, :ie], nfev, status, y
    return integrate


# ---------------------------------------------------------------------------
# CompiledLoop
# ---------------------------------------------------------------------------

class CompiledLoop:
    """A loop of bundled blocks compiled with numba (see the module doc).

    Attributes
    ----------
    system : InterconnectedSystem
        The loop.
    source : str
        The generated loop code (before numba compiles it).
    """

    def __init__(self, system, fast, rhs, out, nws, source):
        self.system, self._fast = system, fast
        self._rhs, self._out, self._nws = rhs, out, nws
        self.source = source
        self._integrate = _make_rk45(rhs)

    def rhs(self, t, x, u=None):
        """State derivative; equals the loop's ``_rhs``."""
        x = np.ascontiguousarray(x, dtype=float).reshape(-1)
        u = np.zeros(self.system.ninputs) if u is None else \
            np.ascontiguousarray(u, dtype=float).reshape(-1)
        xd = np.empty(self.system.nstates)
        self._rhs(float(t), x, u, np.zeros(self._nws), xd)
        return xd

    def out(self, t, x, u=None):
        """System outputs; equal the loop's ``_out``."""
        x = np.ascontiguousarray(x, dtype=float).reshape(-1)
        u = np.zeros(self.system.ninputs) if u is None else \
            np.ascontiguousarray(u, dtype=float).reshape(-1)
        y = np.empty(self.system.noutputs)
        self._out(float(t), x, u, np.zeros(self._nws), y)
        return y

    def simulate(self, T, X0=None, U=0.0, *, method='RK45', rtol=1e-7,
                 atol=1e-9, max_step=None, breakpoints=None, dt=0.01,
                 use_hints=True, warmup=False):
        """Integrate like `nfblocks.simulate` (same grid, restarts at the
        blocks' breakpoints, same RK45), in compiled code.

        With ``use_hints=False`` the blocks' breakpoints and ``max_step``
        are ignored: one RK45 run over the grid, as
        `control.input_output_response` integrates.  ``warmup=True`` runs
        the first three grid points only (to trigger the JIT compilation).

        Only ``method='RK45'`` and constant inputs ``U`` (a scalar or one
        value per input) are compiled; anything else raises ValueError.

        Returns
        -------
        TimeResponseData
            As `nfblocks.simulate`'s, with ``nfev``, ``evaluator =
            'compiled'``, ``segments`` and ``path`` (``'compiled rk45'``).
        """
        import control as ct
        from .simulation import (_initial_state, _segments, _time_grid,
                                 solver_hints)
        if method != 'RK45':
            raise ValueError(f"the compiled path integrates with RK45 only, "
                             f"got method={method!r}")
        sys = self.system
        timepts = _time_grid(T, dt)
        if warmup:
            timepts = timepts[:3]
        X0 = _initial_state(sys, X0)
        Uarr = np.asarray(U, dtype=float)
        m = sys.ninputs
        if Uarr.ndim == 0:
            u = np.full(m, float(Uarr))
        elif Uarr.shape == (m,):
            u = Uarr.copy()
        else:
            raise ValueError(f"the compiled path takes a constant U (a "
                             f"scalar or {m} values), got shape {Uarr.shape}")
        rtol = max(float(rtol), 100 * np.finfo(float).eps)
        atol_v = np.zeros(sys.nstates) + np.asarray(atol, dtype=float)
        if atol_v.shape != (sys.nstates,) or np.any(atol_v < 0):
            raise ValueError("atol must be >= 0, a scalar or one per state")
        bps, hint = solver_hints(sys) if use_hints else ((), math.inf)
        if breakpoints is not None:
            bps = tuple(sorted(set(bps) | {float(b) for b in breakpoints}))
        max_step = hint if max_step is None else float(max_step)
        X = np.empty((sys.nstates, timepts.size))
        x = X0
        ws = np.zeros(self._nws)
        nfev = 0
        segments = []
        for a, b, sel, teval, last in _segments(timepts, bps):
            tcap = float(np.nextafter(b, a)) if not last or b in bps \
                else math.inf
            ys, nf, status, _ = self._integrate(
                float(a), float(b), np.ascontiguousarray(x), u, ws,
                np.ascontiguousarray(teval), rtol, atol_v, max_step, tcap)
            nfev += nf
            if status != 0:
                raise RuntimeError(f"compiled RK45 failed on [{a}, {b}]: "
                                   f"step size too small")
            x = ys[:, -1].copy()
            X[:, sel] = ys if last else ys[:, :-1]
            segments.append((a, b))
        Y = np.empty((sys.noutputs, timepts.size))
        yk = np.empty(sys.noutputs)
        for i, t in enumerate(timepts):
            self._out(float(t), np.ascontiguousarray(X[:, i]), u, ws, yk)
            Y[:, i] = yk
        resp = ct.TimeResponseData(
            timepts, Y, X, np.tile(u[:, None], (1, timepts.size)),
            output_labels=sys.output_labels, state_labels=sys.state_labels,
            input_labels=sys.input_labels,
            title=f'nfblocks compiled simulation of {sys.name}',
            sysname=sys.name, issiso=sys.issiso(), return_x=True)
        resp.nfev = nfev
        resp.evaluator = 'compiled'
        resp.path = 'compiled rk45'
        resp.segments = segments
        return resp


def compile_loop(loop, *, check=True, warn=True):
    """Compile a loop of bundled blocks; None (and a notice) otherwise.

    Parameters
    ----------
    loop : InterconnectedSystem
        E.g. from `nfblocks.closed_loop` or `nfblocks.paper.scenarios.build`.
    check : bool, default True
        Compare every block kernel with the block's Python functions at a
        few random points first.
    warn : bool, default True
        Issue a one-line `CompileWarning` when returning None.

    Returns
    -------
    CompiledLoop or None
        None when numba is missing, a block is not a compiled kind, a kernel
        disagrees with its block, or the loop has an algebraic loop.
    """
    def fail(why):
        if warn:
            warnings.warn(f"nfblocks.engine.compiled: {why}; using the Python "
                          f"path", CompileWarning, stacklevel=3)
        return None

    if numba is None:
        return fail("numba is not installed (pip install nfblocks[fast])")
    if not loop.isctime():
        return fail("only continuous-time loops are compiled")
    fast = fastsim.compile_interconnect(loop, warn=False)
    if fast is None:
        return fail("the loop has an algebraic loop")
    kernels = {}
    rng = np.random.default_rng(12345)
    for leaf in fast._graph.leaves:
        try:
            out, upd = _block_kernels(leaf.sys)
        except _NotCompilable:
            return fail(f"block {leaf.name!r} is not a bundled block kind")
        if check and not _check_kernels(leaf, out, upd, rng):
            return fail(f"the kernel of block {leaf.name!r} disagrees with "
                        f"the block")
        kernels[leaf.index] = (out, upd)
    rhs, out, nws, src = _codegen(fast, kernels)
    return CompiledLoop(loop, fast, rhs, out, nws, src)
