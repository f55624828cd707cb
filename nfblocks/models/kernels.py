"""Kernels of the planar point-mass chain, written once for every n.

The arm: link ``j`` (``j = 0 .. n-1``) has length ``lengths[j]`` and a point
mass ``masses[j]`` at its tip; the joint angles ``q`` are relative, the
first measured from the horizontal, so the absolute angle of link ``j`` is
``th_j = q_0 + ... + q_j`` and the tip of link ``k`` is at
``p_k = sum_{j <= k} lengths[j] (cos th_j, sin th_j)``.  From the tip
Jacobians ``J_k = dp_k/dq``:

* inertia ``M(q) = sum_k m_k J_k^T J_k``;
* Coriolis/centripetal ``Vm`` from the Christoffel symbols of ``M``,
  ``Vm_kj = sum_i c_ijk dq_i``, ``c_ijk = (dM_kj/dq_i + dM_ki/dq_j
  - dM_ij/dq_k) / 2``, so that ``Mdot - 2 Vm`` is skew-symmetric;
* gravity ``G = dP/dq`` with ``P = g sum_k m_k y_k`` (``y`` up);
* friction ``F = viscous dq + coulomb tanh(dq / smoothing)``;
* the manipulator equation (the paper's eq. 11)
  ``tau = M ddq + Vm dq + G + F + tau_d``.

How they are computed.  With ``mu_j = sum_{k >= j} m_k`` (the mass at and
beyond tip ``j``), ``w_jj' = a_j a_j' mu_max(j,j')`` (``a = lengths``),
``M_il = sum_{j >= i, j' >= l} w_jj' cos(th_j - th_j')``.  The tables of
these suffix sums, ``CC`` (with ``cos``) and the antisymmetric ``SS`` (with
``sin``), give ``M`` and its derivatives in closed form::

    M_il       = CC[i, l]
    dM_il/dq_k = SS[i, max(l, k)] - SS[max(i, k), l]

and with ``GC[i] = sum_{j >= i} mu_j a_j cos th_j`` (``GS`` with ``sin``),
``G_i = g GC[i]``, ``dG_i/dq_k = -g GS[max(i, k)]`` and ``P = g GS[0]``.
The Coriolis/centripetal vector ``Vm dq`` (the same for every ``Vm`` that
the Christoffel symbols give) comes from the centripetal acceleration of
the tips, in O(n^2): with the absolute rates ``om_j = dq_0 + ... + dq_j``,

    (Vm dq)_i = sum_{j' >= i} sum_j w_j'j sin(th_j' - th_j) om_j^2

whose derivatives in ``q`` and ``dq`` follow term by term.

Every function here is a plain loop over float64 arrays (outputs written
into arrays passed in), in the part of Python that numba compiles.  When
numba is installed the module-level names are numba dispatchers (compiled
on their first call, cached on disk), so the block kernels that call them
jit, and the Python methods of :class:`~nfblocks.PlanarArm` run compiled;
the original Python function of each is its ``py_func``.

Examples
--------
>>> import numpy as np
>>> from nfblocks.models import kernels
>>> M = np.empty((2, 2))
>>> kernels.inertia(np.array([0.0, 0.0]), np.array([1.0, 1.0]),
...                 np.array([1.0, 1.0]), M)
>>> M.tolist()
[[5.0, 2.0], [2.0, 1.0]]
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import JITTED as _JITTED, jit as _jit

__all__ = ['chain_tables', 'inertia', 'inertia_derivative', 'coriolis',
           'gravity', 'potential', 'energy', 'friction',
           'friction_derivative', 'bias', 'bias_jacobians',
           'forward_dynamics', 'inverse_dynamics', 'forward_jacobians',
           'cholesky', 'cholesky_solve', 'JITTED']


# ---------------------------------------------------------------------------
# the tables
# ---------------------------------------------------------------------------

def chain_tables(q, masses, lengths, T, V):
    """Fill the suffix-sum tables of the chain at ``q`` (module docstring).

    Parameters
    ----------
    q, masses, lengths : ndarray, shape (n,)
    T : ndarray, shape (2, n, n)
        Out: ``T[0]`` is ``CC`` (that is ``M(q)``), ``T[1]`` the
        antisymmetric sine table ``SS``.
    V : ndarray, shape (5, n) or more rows
        Out: ``V[0]`` is ``GC``, ``V[1]`` is ``GS``, then ``V[2]``,
        ``V[3]``, ``V[4]`` hold ``cos th``, ``sin th`` and ``mu``.
    """
    n = q.size
    th = 0.0
    for j in range(n):
        th += q[j]
        V[2, j] = math.cos(th)
        V[3, j] = math.sin(th)
    acc = 0.0
    for j in range(n - 1, -1, -1):
        acc += masses[j]
        V[4, j] = acc
    # C_jj' and S_jj' (S antisymmetric, S_jj = 0); mu_max(j, k) = mu_k
    for j in range(n):
        for k in range(j, n):
            w = lengths[j] * lengths[k] * V[4, k]
            cv = w * (V[2, j] * V[2, k] + V[3, j] * V[3, k])
            sv = w * (V[3, j] * V[2, k] - V[2, j] * V[3, k])
            T[0, j, k] = cv
            T[0, k, j] = cv
            T[1, j, k] = sv
            T[1, k, j] = -sv
    # two-dimensional suffix sums, in place, from the far corner
    for i in range(n - 1, -1, -1):
        for l in range(n - 1, -1, -1):
            for t in range(2):
                v = T[t, i, l]
                if i + 1 < n:
                    v += T[t, i + 1, l]
                if l + 1 < n:
                    v += T[t, i, l + 1]
                if i + 1 < n and l + 1 < n:
                    v -= T[t, i + 1, l + 1]
                T[t, i, l] = v
    gc = 0.0
    gs = 0.0
    for j in range(n - 1, -1, -1):
        w = V[4, j] * lengths[j]
        gc += w * V[2, j]
        gs += w * V[3, j]
        V[0, j] = gc
        V[1, j] = gs


def _dM(T, i, l, k):
    """``dM_il/dq_k`` from the sine table."""
    return T[1, i, max(l, k)] - T[1, max(i, k), l]


def _tables(q, masses, lengths):
    n = q.size
    T = np.empty((2, n, n))
    V = np.empty((6, n))
    chain_tables(q, masses, lengths, T, V)
    return T, V


def _coriolis_times(V, dq, lengths, h):
    """``h = Vm dq`` in O(n^2) from the tip kinematics (module docstring);
    uses ``V[5]`` as scratch."""
    n = dq.size
    w = 0.0
    for j in range(n):
        w += dq[j]
        V[5, j] = w * w
    acc = 0.0
    for jp in range(n - 1, -1, -1):
        r = 0.0
        for j in range(n):
            r += lengths[j] * V[4, max(j, jp)] * V[5, j] \
                * (V[3, jp] * V[2, j] - V[2, jp] * V[3, j])
        acc += lengths[jp] * r
        h[jp] = acc


# ---------------------------------------------------------------------------
# model terms
# ---------------------------------------------------------------------------

def inertia(q, masses, lengths, M):
    """Write ``M(q)`` (n, n) into ``M``."""
    n = q.size
    T, V = _tables(q, masses, lengths)
    for i in range(n):
        for l in range(n):
            M[i, l] = T[0, i, l]


def inertia_derivative(q, masses, lengths, dM):
    """Write ``dM/dq_k`` into ``dM[k]`` ((n, n, n), index k first)."""
    n = q.size
    T, V = _tables(q, masses, lengths)
    for k in range(n):
        for i in range(n):
            for l in range(n):
                dM[k, i, l] = _dM(T, i, l, k)


def coriolis(q, dq, masses, lengths, Vm):
    """Write ``Vm(q, dq)`` (n, n) into ``Vm`` (Christoffel symbols of M)."""
    n = q.size
    T, V = _tables(q, masses, lengths)
    for k in range(n):
        for j in range(n):
            acc = 0.0
            for i in range(n):
                acc += (_dM(T, k, j, i) + _dM(T, k, i, j)
                        - _dM(T, i, j, k)) * dq[i]
            Vm[k, j] = 0.5 * acc


def gravity(q, masses, lengths, g, G):
    """Write the gravity torque ``G(q) = dP/dq`` (n,) into ``G``."""
    n = q.size
    T, V = _tables(q, masses, lengths)
    for i in range(n):
        G[i] = g * V[0, i]


def potential(q, masses, lengths, g):
    """Potential energy ``g sum_k m_k y_k`` (J) of the tip masses."""
    acc = 0.0
    y = 0.0
    th = 0.0
    for k in range(q.size):
        th += q[k]
        y += lengths[k] * math.sin(th)
        acc += masses[k] * y
    return g * acc


def energy(q, dq, masses, lengths, g):
    """Kinetic plus potential energy ``dq^T M dq / 2 + P`` (J)."""
    n = q.size
    T, V = _tables(q, masses, lengths)
    K = 0.0
    for i in range(n):
        for l in range(n):
            K += dq[i] * T[0, i, l] * dq[l]
    return 0.5 * K + g * V[1, 0]


def friction(dq, viscous, coulomb, smoothing, F):
    """Write ``viscous dq + coulomb tanh(dq / smoothing)`` into ``F``."""
    for i in range(dq.size):
        F[i] = viscous[i] * dq[i] + coulomb[i] * math.tanh(dq[i] / smoothing)


def _sech2(z):
    e = math.exp(-2.0 * abs(z))
    return 4.0 * e / ((1.0 + e) * (1.0 + e))


def friction_derivative(dq, viscous, coulomb, smoothing, dF):
    """Write the diagonal of ``dF/d(dq)`` into ``dF`` (n,)."""
    for i in range(dq.size):
        dF[i] = viscous[i] + coulomb[i] / smoothing \
            * _sech2(dq[i] / smoothing)


def _bias_from_tables(V, dq, lengths, g, viscous, coulomb, smoothing, N):
    _coriolis_times(V, dq, lengths, N)
    for i in range(dq.size):
        N[i] += g * V[0, i] + viscous[i] * dq[i]
        if coulomb[i] != 0.0:                   # tanh costs ~30 ns
            N[i] += coulomb[i] * math.tanh(dq[i] / smoothing)


def bias(q, dq, masses, lengths, g, viscous, coulomb, smoothing, N):
    """Write ``N + F = Vm dq + G + F`` (n,) into ``N``."""
    T, V = _tables(q, masses, lengths)
    _bias_from_tables(V, dq, lengths, g, viscous, coulomb, smoothing, N)


def _bias_jacobians_from_tables(V, dq, lengths, g, viscous, coulomb,
                                smoothing, dNdq, dNddq):
    n = dq.size
    w = 0.0
    for j in range(n):
        w += dq[j]
        V[5, j] = w                                     # omega_j
    for i in range(n):
        for m in range(n):
            aq = 0.0
            adq = 0.0
            for jp in range(i, n):
                for j in range(n):
                    wt = lengths[jp] * lengths[j] * V[4, max(j, jp)]
                    om = V[5, j]
                    if jp >= m and j < m:
                        aq += wt * om * om * (V[2, jp] * V[2, j]
                                              + V[3, jp] * V[3, j])
                    elif j >= m and jp < m:
                        aq -= wt * om * om * (V[2, jp] * V[2, j]
                                              + V[3, jp] * V[3, j])
                    if j >= m:
                        adq += 2.0 * wt * om * (V[3, jp] * V[2, j]
                                                - V[2, jp] * V[3, j])
            dNdq[i, m] = aq - g * V[1, max(i, m)]
            dNddq[i, m] = adq
        dNddq[i, i] += viscous[i] + coulomb[i] / smoothing \
            * _sech2(dq[i] / smoothing)


def bias_jacobians(q, dq, masses, lengths, g, viscous, coulomb, smoothing,
                   dNdq, dNddq):
    """Write ``d(Vm dq + G + F)/dq`` and ``.../d(dq)`` ((n, n) each)."""
    T, V = _tables(q, masses, lengths)
    _bias_jacobians_from_tables(V, dq, lengths, g, viscous, coulomb,
                                smoothing, dNdq, dNddq)


# ---------------------------------------------------------------------------
# dynamics
# ---------------------------------------------------------------------------

def cholesky(A):
    """Overwrite the lower triangle of the symmetric positive definite
    ``A`` with its Cholesky factor ``L`` (``A = L L^T``)."""
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            v = A[i, j]
            for k in range(j):
                v -= A[i, k] * A[j, k]
            A[i, j] = v / d


def cholesky_solve(L, b, x):
    """Solve ``L L^T x = b`` (``L`` from :func:`cholesky`); ``x`` may be
    ``b``."""
    n = b.size
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * x[k]
        x[i] = v / L[i, i]
    for i in range(n - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, n):
            v -= L[k, i] * x[k]
        x[i] = v / L[i, i]


def forward_dynamics(q, dq, tau, tau_d, masses, lengths, g, viscous, coulomb,
                     smoothing, ddq):
    """Write ``ddq = M^-1 (tau - Vm dq - G - F - tau_d)`` into ``ddq``."""
    n = q.size
    T, V = _tables(q, masses, lengths)
    _bias_from_tables(V, dq, lengths, g, viscous, coulomb, smoothing, ddq)
    for i in range(n):
        ddq[i] = tau[i] - tau_d[i] - ddq[i]
    L = T[0]
    cholesky(L)
    cholesky_solve(L, ddq, ddq)


def inverse_dynamics(q, dq, ddq, masses, lengths, g, viscous, coulomb,
                     smoothing, tau):
    """Write ``tau = M ddq + Vm dq + G + F`` into ``tau``."""
    n = q.size
    T, V = _tables(q, masses, lengths)
    _bias_from_tables(V, dq, lengths, g, viscous, coulomb, smoothing, tau)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += T[0, i, j] * ddq[j]
        tau[i] += acc


def forward_jacobians(q, dq, tau, tau_d, masses, lengths, g, viscous,
                      coulomb, smoothing, Jq, Jdq, Jtau):
    """Write the derivatives of :func:`forward_dynamics`.

    With ``ddq = M^-1 (tau - N - F - tau_d)``::

        d ddq/dq_k  = -M^-1 (dM/dq_k ddq + dN/dq_k)
        d ddq/d dq  = -M^-1 dN/d dq
        d ddq/d tau =  M^-1            (d ddq/d tau_d = -M^-1)
    """
    n = q.size
    T, V = _tables(q, masses, lengths)
    b = np.empty(n)
    _bias_from_tables(V, dq, lengths, g, viscous, coulomb, smoothing, b)
    for i in range(n):
        b[i] = tau[i] - tau_d[i] - b[i]
    _bias_jacobians_from_tables(V, dq, lengths, g, viscous, coulomb,
                                smoothing, Jq, Jdq)
    L = T[0].copy()
    cholesky(L)
    ddq = np.empty(n)
    cholesky_solve(L, b, ddq)
    col = np.empty(n)
    for k in range(n):
        # column k of -(dM/dq_k ddq + dN/dq_k)
        for i in range(n):
            acc = Jq[i, k]
            for l in range(n):
                acc += _dM(T, i, l, k) * ddq[l]
            col[i] = -acc
        cholesky_solve(L, col, col)
        for i in range(n):
            Jq[i, k] = col[i]
        for i in range(n):
            col[i] = -Jdq[i, k]
        cholesky_solve(L, col, col)
        for i in range(n):
            Jdq[i, k] = col[i]
        for i in range(n):
            col[i] = 1.0 if i == k else 0.0
        cholesky_solve(L, col, col)
        for i in range(n):
            Jtau[i, k] = col[i]


# ---------------------------------------------------------------------------
# numba: every name above becomes a dispatcher (compiled lazily, once)
# ---------------------------------------------------------------------------

#: Whether the module-level kernels are numba dispatchers.
JITTED = _JITTED

if JITTED:
    # the helpers are inlined into their callers at numba's IR level, so
    # no array reference counting happens per call in the inner loops
    _sech2 = _jit(_sech2, 'always')
    _dM = _jit(_dM, 'always')
    _tables = _jit(_tables, 'always')
    _coriolis_times = _jit(_coriolis_times, 'always')
    _bias_from_tables = _jit(_bias_from_tables, 'always')
    _bias_jacobians_from_tables = _jit(_bias_jacobians_from_tables)
    chain_tables = _jit(chain_tables, 'always')
    inertia = _jit(inertia)
    inertia_derivative = _jit(inertia_derivative)
    coriolis = _jit(coriolis)
    gravity = _jit(gravity)
    potential = _jit(potential)
    energy = _jit(energy)
    friction = _jit(friction)
    friction_derivative = _jit(friction_derivative)
    bias = _jit(bias)
    bias_jacobians = _jit(bias_jacobians)
    cholesky = _jit(cholesky, 'always')
    cholesky_solve = _jit(cholesky_solve, 'always')
    forward_dynamics = _jit(forward_dynamics)
    inverse_dynamics = _jit(inverse_dynamics)
    forward_jacobians = _jit(forward_jacobians)
