"""The NFN law, written once: the kernels of the NFN estimator block and
their analytic Jacobians.

:func:`nfn_output` (eq. 19) and one update law for eq. (24) and every
modification (``_nfn_law``, selected by the integer constant ``mod``; one
update kernel per modification passes it that modification's params) are
loop-style functions over plain arrays, which run in Python and, compiled
by numba, in the fast backends.  The switches (:func:`hop_switch`,
:func:`switching_sigma`, :func:`deadzone_gain`) are small scalar functions
the law and the Jacobians share; the Jacobians (numpy) read the same
kernel tuple ``p``.

The names are public through :mod:`nfblocks.blocks.nfn`.
"""

import math

import numpy as np

from .regressors import (_jitable, _terms_values, sigmoid_terms,
                         terms_from_constants)

__all__ = ['MODIFICATIONS', 'nfn_output', 'nfn_update', 'hop_switch',
           'switching_sigma', 'deadzone_gain']

#: Accepted values of the ``modification`` argument.
MODIFICATIONS = (None, 'hopping', 'sigma', 'switching-sigma', 'e',
                 'deadzone')

# Integer codes of the modifications (the block constant ``mod``).
_NONE, _HOPPING, _SIGMA, _SWITCHING, _EMOD, _DEADZONE = range(6)
_CODES = dict(zip(MODIFICATIONS, range(6)))


# ---------------------------------------------------------------------------
# The kernels (loop style, numba-compatible).  The switches are small
# scalar functions used by the law and by the Jacobian/diagnostics alike.

@_jitable
def scaled_norm(v, start, n):
    """The 2-norm of ``v[start:start + n]``, scaled by its largest entry so
    that it neither underflows (|v| < 1e-154 would square to zero) nor
    overflows."""
    big = 0.0
    for i in range(start, start + n):
        a = abs(v[i])
        if a > big:
            big = a
    if big == 0.0 or not math.isfinite(big):
        return big
    acc = 0.0
    for i in range(start, start + n):
        a = v[i] / big
        acc += a * a
    return big * math.sqrt(acc)


@_jitable
def hop_switch(proj, dproj, bound):
    """The hopping switch of eq. (31), Remark 2 ("elegant version").

    True iff ``|proj| >= bound`` and the plain update of the projection
    ``dproj`` points out of ``|proj| <= bound`` (``sign(proj) dproj > 0``).

    Examples
    --------
    >>> from nfblocks.blocks.nfn import hop_switch
    >>> hop_switch(5.0, 1.0, 5.0), hop_switch(5.0, -1.0, 5.0)
    (True, False)
    >>> hop_switch(-6.0, -1.0, 5.0), hop_switch(4.0, 1.0, 5.0)
    (True, False)
    """
    if proj >= bound:
        return dproj > 0.0
    if proj <= -bound:
        return dproj < 0.0
    return False


@_jitable
def switching_sigma(wn, threshold, sigma):
    """The continuous switching sigma of [29]: ``0`` for ``wn <= M_0``,
    ``sigma (wn/M_0 - 1)`` up to ``2 M_0``, then ``sigma``.

    Examples
    --------
    >>> from nfblocks.blocks.nfn import switching_sigma
    >>> [switching_sigma(w, 1.0, 0.8) for w in (0.5, 1.5, 3.0)]
    [0.0, 0.4, 0.8]
    """
    q = wn / threshold
    if q <= 1.0:
        return 0.0
    if q <= 2.0:
        return sigma * (q - 1.0)
    return sigma


@_jitable
def deadzone_gain(rn, r0):
    """The continuous radial dead zone: ``max(0, 1 - r0/||r||)``.

    Examples
    --------
    >>> from nfblocks.blocks.nfn import deadzone_gain
    >>> deadzone_gain(0.05, 0.1), deadzone_gain(0.5, 0.1)
    (0.0, 0.8)
    """
    if rn > r0:
        return 1.0 - r0 / rn
    return 0.0


def nfn_output(t, x, u, p, y):
    """Output kernel, eq. (19): ``y_i = sum_l (Xf_i . W_il) s_l(u[:5n])``.

    ``x`` is the flat weight vector (C order of ``(n, L, m)``), ``u`` the
    input ``[x, r]`` (or just ``x``), ``p`` the block's kernel tuple.
    """
    n, L, m = p.n, p.L, p.m
    Xf = p.Xf
    s = np.empty(L)
    sigmoid_terms(u, p.terms_first, p.terms_gather, p.terms_ptr, p.terms_idx,
                  p.terms_exp, p.terms_ninputs, p.terms_a, p.terms_beta,
                  p.terms_gamma, s)
    for i in range(n):
        f = 0.0
        for l in range(L):
            base = (i * L + l) * m
            proj = 0.0
            for k in range(m):
                proj += x[base + k] * Xf[i, k]
            f += proj * s[l]
        y[i] = f


@_jitable(inline=True)
def _nfn_law(w, u, p, vec, scal, dw):
    """``dW/dt``: eq. (24) and every modification, once; ``p.mod`` selects.

    ``vec`` (per joint) and ``scal`` are the modification's data: hopping
    ``(bound, kappa)``, sigma ``(-, sigma)``, switching sigma ``(threshold,
    sigma)``, e-modification ``(-, nu)``, dead zone ``(-, r0)``.
    """
    n, L, m, nx, mod = p.n, p.L, p.m, p.nx, p.mod
    Xf, Df = p.Xf, p.Df
    s = np.empty(L)
    sigmoid_terms(u, p.terms_first, p.terms_gather, p.terms_ptr, p.terms_idx,
                  p.terms_exp, p.terms_ninputs, p.terms_a, p.terms_beta,
                  p.terms_gamma, s)
    rn = scaled_norm(u, nx, n)
    c = 1.0
    if mod == _DEADZONE:
        c = deadzone_gain(rn, scal)
    for i in range(n):
        d = Df[i]
        g = c * d * u[nx + i]
        XX = 0.0
        for k in range(m):
            XX += Xf[i, k] * Xf[i, k]
        for l in range(L):
            base = (i * L + l) * m
            gs = g * s[l]                     # eq. (24): Xf_i^T d_fi r_i s_l
            for k in range(m):
                dw[base + k] = gs * Xf[i, k]
            if mod == _HOPPING:               # eq. (31)
                proj = 0.0
                for k in range(m):
                    proj += w[base + k] * Xf[i, k]
                # Xf_i . P_il = XX gs, so its sign is that of gs
                if hop_switch(proj, gs, vec[i]):
                    h = scal * d * rn * proj / XX
                    for k in range(m):
                        dw[base + k] -= h * Xf[i, k]
            elif mod == _SIGMA:
                lk = scal * d
                for k in range(m):
                    dw[base + k] -= lk * w[base + k]
            elif mod == _SWITCHING:
                wn2 = 0.0
                for k in range(m):
                    wn2 += w[base + k] * w[base + k]
                lk = switching_sigma(math.sqrt(wn2), vec[i], scal) * d
                if lk != 0.0:
                    for k in range(m):
                        dw[base + k] -= lk * w[base + k]
            elif mod == _EMOD:
                lk = scal * d * rn
                for k in range(m):
                    dw[base + k] -= lk * w[base + k]


# One update kernel per modification: each passes the law its own params
# (a kernel can only read the fields its block's tuple has).
def nfn_update(t, x, u, p, dx):
    """Update kernel, ideal law (24): ``dW_il/dt = Xf_i^T d_fi r_i s_l``.
    (:func:`_nfn_law` with ``mod = 0``; the other modifications' kernels
    call the same law.)"""
    _nfn_law(x, u, p, p.Df, 0.0, dx)


def _nfn_update_hopping(t, x, u, p, dx):
    _nfn_law(x, u, p, p.bound, p.kappa, dx)


def _nfn_update_sigma(t, x, u, p, dx):
    _nfn_law(x, u, p, p.Df, p.sigma, dx)


def _nfn_update_switching(t, x, u, p, dx):
    _nfn_law(x, u, p, p.threshold, p.sigma, dx)


def _nfn_update_e(t, x, u, p, dx):
    _nfn_law(x, u, p, p.Df, p.nu, dx)


def _nfn_update_deadzone(t, x, u, p, dx):
    _nfn_law(x, u, p, p.Df, p.r0, dx)


_UPDATES = {None: nfn_update, 'hopping': _nfn_update_hopping,
            'sigma': _nfn_update_sigma,
            'switching-sigma': _nfn_update_switching, 'e': _nfn_update_e,
            'deadzone': _nfn_update_deadzone}


# ---------------------------------------------------------------------------
# Analytic Jacobians and diagnostics (numpy; they read the same p).

def _proj_flat(w, p):
    """Projections ``p_il`` with the kernel's summation order, (n, L)."""
    n, L, m = p.n, p.L, p.m
    W = np.asarray(w, dtype=float).reshape(n, L, m)
    out = np.zeros((n, L))
    for k in range(m):
        out += W[:, :, k] * p.Xf[:, k][:, None]
    return out


def _hop_mask(w, u, p):
    """Where the hop of eq. (31) is on, boolean (n, L), with the kernel's
    arithmetic and :func:`hop_switch`."""
    n, L, nx = p.n, p.L, p.nx
    s = _terms_values(u, p)
    proj = _proj_flat(w, p)
    active = np.zeros((n, L), dtype=bool)
    for i in range(n):
        g = 1.0 * p.Df[i] * u[nx + i]
        for l in range(L):
            active[i, l] = hop_switch(proj[i, l], g * s[l], p.bound[i])
    return active


def _block_diag(blocks, N):
    # blocks (n, L, m, m) -> dense (N, N) block-diagonal matrix
    n, L, m = blocks.shape[:3]
    nL = n * L
    A = np.zeros((nL, m, nL, m))
    idx = np.arange(nL)
    A[idx, :, idx, :] = blocks.reshape(nL, m, m)
    return A.reshape(N, N)


def _output_jac(w, x, p, terms):
    n, L, m = p.n, p.L, p.m
    Xf = np.asarray(p.Xf)
    s = _terms_values(x, p)
    C = np.eye(n)[:, :, None, None] * (s[None, :, None] * Xf[:, None, :])[
        None]
    Dx = _proj_flat(w, p) @ terms.jacobian(np.asarray(x[:p.nx]))
    return C.reshape(n, n * L * m), Dx


def _update_jac(w, u, p, terms):
    """``(A, Bx, Br)`` of the update law at flat weights ``w`` and input
    ``u = [x, r]`` (Jacobian of the active branch)."""
    n, L, m, nx, mod = p.n, p.L, p.m, p.nx, p.mod
    N = n * L * m
    Xf, Df = np.asarray(p.Xf), np.asarray(p.Df)
    W = np.asarray(w, dtype=float).reshape(n, L, m)
    xin, r = np.asarray(u[:nx]), np.asarray(u[nx:nx + n])
    XX = np.einsum('ik,ik->i', Xf, Xf)
    Xf3 = Xf[:, None, :]
    Dfw = np.repeat(Df, L * m)
    s = _terms_values(u, p)
    J = terms.jacobian(xin)                                  # (L, nx)
    g = Df * r
    Bx = (g[:, None, None, None] * Xf3[..., None]
          * J[None, :, None, :]).reshape(N, nx)
    base = Df[:, None, None] * s[None, :, None] * Xf3
    Br = (base[..., None] * np.eye(n)[:, None, None, :]).reshape(N, n)
    A = np.zeros((N, N))
    rn = scaled_norm(np.asarray(r, dtype=float), 0, n)
    rhat = r / rn if rn > 0 else np.zeros(n)
    if mod == _SIGMA:
        A = np.diag(-p.sigma * Dfw)
    elif mod == _SWITCHING:
        thr = np.asarray(p.threshold)
        wn = np.sqrt(np.einsum('ilk,ilk->il', W, W))
        sig = np.array([[switching_sigma(wn[i, l], thr[i], p.sigma)
                         for l in range(L)] for i in range(n)])
        ratio = wn / thr[:, None]
        slope = np.where((ratio > 1.0) & (ratio < 2.0),
                         p.sigma / thr[:, None], 0.0)
        safe = np.where(wn > 0, wn, 1.0)
        blocks = (sig[:, :, None, None] * np.eye(m)
                  + (slope / safe)[:, :, None, None]
                  * W[..., :, None] * W[..., None, :])
        A = _block_diag(-Df[:, None, None, None] * blocks, N)
    elif mod == _EMOD:
        A = np.diag(-p.nu * rn * Dfw)
        Br = Br - p.nu * np.outer(Dfw * W.ravel(), rhat)
    elif mod == _DEADZONE:
        c = deadzone_gain(rn, p.r0)
        if c > 0.0:
            P = (g[:, None, None] * s[None, :, None] * Xf3).ravel()
            Br = c * Br + np.outer(P, (p.r0 / rn) * rhat / rn)
            Bx = c * Bx
        else:
            Bx = np.zeros_like(Bx)
            Br = np.zeros_like(Br)
    elif mod == _HOPPING:
        active = _hop_mask(w, u, p)
        if np.any(active):
            proj = _proj_flat(w, p)
            coef = np.where(active, p.kappa, 0.0) * (Df / XX)[:, None]
            outer = Xf[:, :, None] * Xf[:, None, :]
            blocks = (coef * rn)[:, :, None, None] * outer[:, None]
            A = _block_diag(-blocks, N)
            H = (coef * proj)[:, :, None] * Xf3                # (n, L, m)
            Br = Br - np.outer(H.ravel(), rhat)
    return A, Bx, Br


def _nfn_jacobian(t, x, u, p):
    """Block Jacobian ``(A, B, C, D)`` at ``(x, u)`` with the params of
    ``p`` (active branch where the law switches)."""
    terms = terms_from_constants(p)
    n = p.n
    A, Bx, Br = _update_jac(x, u, p, terms)
    C, Dx = _output_jac(x, u, p, terms)
    return A, np.hstack([Bx, Br]), C, np.hstack([Dx, np.zeros((n, n))])

