"""Rigid manipulator models (SPEC §1, the paper's eq. 11).

A model is an immutable description of a robot arm.  Everything that changes
during a run (joint angles and rates) is passed in; nothing is stored.  Any
object that meets the :class:`Manipulator` protocol can be used by every
block of nfblocks:

================================  ==========================================
member                            meaning
================================  ==========================================
``n``                             number of joints (degrees of freedom)
``inertia(q)``                    M(q), (n, n), symmetric positive definite
``coriolis(q, dq)``               Vm(q, dq), (n, n), with Mdot - 2 Vm skew
``gravity(q)``                    G(q), (n,)
``friction(dq)``                  F(dq), (n,)
``forward_dynamics(q, dq, tau,    ddq = M^-1 (tau - Vm dq - G - F - tau_d)
tau_d=None)``
``inverse_dynamics(q, dq, ddq)``  tau = M ddq + Vm dq + G + F
================================  ==========================================

The models here also provide ``jacobians(q, dq, tau, tau_d=None)``, the
derivatives of the forward dynamics, analytic for :class:`TwoLinkArm` and by
central differences (see :func:`numerical_jacobians`) for models that do not
provide them in closed form.

The manipulator equation is

    tau = M(q) ddq + Vm(q, dq) dq + G(q) + F(dq) + tau_d          (11)

where ``tau_d`` is a disturbance torque on the dynamics side.

**Reading (SPEC §1):** the paper prints ``[dx3 dx4]^T = -M^-1 (N + tau)``;
that sign is a typo, and the plant here is
``ddq = M^-1 (tau - N - F(dq) - tau_d)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ['Manipulator', 'Friction', 'TwoLinkArm', 'PlanarArm',
           'ThreeLinkArm', 'numerical_jacobians', 'check_model']


@runtime_checkable
class Manipulator(Protocol):
    """Protocol met by every n-DOF manipulator model used by nfblocks.

    Arrays in and out are 1-D numpy arrays of length ``n`` (matrices are
    ``(n, n)``).  Implementations must be side-effect free.
    """

    n: int

    def inertia(self, q): ...

    def coriolis(self, q, dq): ...

    def gravity(self, q): ...

    def friction(self, dq): ...

    def forward_dynamics(self, q, dq, tau, tau_d=None): ...

    def inverse_dynamics(self, q, dq, ddq): ...


def _positive(name, value, allow_zero=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        expected = 'a finite number >= 0' if allow_zero else \
            'a finite number > 0'
        raise ValueError(f"{name} must be {expected}, got {value!r}")
    return v


def _vector(name, value, n):
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(
            f"{name} must be a scalar or have shape ({n},), got shape "
            f"{arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


@dataclass(frozen=True)
class Friction:
    """Joint friction ``F(dq) = viscous * dq + coulomb * tanh(dq / smoothing)``.

    The Coulomb part is smoothed by ``tanh`` so the plant stays Lipschitz
    (a plain ``sign`` makes the dynamics discontinuous at ``dq = 0``, which
    adaptive ODE solvers handle badly).  As ``smoothing -> 0`` it tends to
    ``coulomb * sign(dq)``.

    Parameters
    ----------
    viscous : float or array_like, optional
        Viscous coefficients, N m s/rad, per joint or one for all (>= 0).
    coulomb : float or array_like, optional
        Coulomb friction levels, N m, per joint or one for all (>= 0).
    smoothing : float, optional
        Rate, rad/s, over which the Coulomb term rises (> 0).

    Examples
    --------
    >>> f = Friction(viscous=0.5, coulomb=1.0, smoothing=0.01)
    >>> arm = TwoLinkArm(friction=f)
    >>> arm.friction([1.0, -1.0]).round(3)
    array([ 1.5, -1.5])
    """

    viscous: object = 0.0
    coulomb: object = 0.0
    smoothing: float = 1e-2

    def __post_init__(self):
        for name in ('viscous', 'coulomb'):
            try:
                v = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise TypeError(
                    f"Friction {name} must be a number or an array of "
                    f"numbers, got {getattr(self, name)!r}") from None
            if not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(
                    f"Friction {name} must be finite and >= 0, got "
                    f"{getattr(self, name)!r}")
        _positive('Friction smoothing', self.smoothing)

    def __call__(self, dq):
        dq = np.asarray(dq, dtype=float)
        return (np.asarray(self.viscous) * dq
                + np.asarray(self.coulomb) * np.tanh(dq / self.smoothing))

    def derivative(self, dq):
        """Return ``dF/d(dq)`` as a diagonal matrix."""
        dq = np.asarray(dq, dtype=float)
        c = np.asarray(self.coulomb, dtype=float)
        d = (np.asarray(self.viscous) + c / self.smoothing
             / np.cosh(dq / self.smoothing) ** 2)
        return np.diag(np.broadcast_to(d, dq.shape).astype(float))


def _check_friction(friction, n):
    if friction is None:
        return None
    if not isinstance(friction, Friction):
        raise TypeError(
            f"friction must be None or a Friction, got {friction!r}")
    for name in ('viscous', 'coulomb'):
        v = np.asarray(getattr(friction, name))
        if v.ndim and v.shape != (n,):
            raise ValueError(
                f"friction {name} must be a scalar or have shape ({n},), "
                f"got shape {v.shape}")
    return friction


class _ModelBase:
    """Forward/inverse dynamics and Jacobians from M, Vm, G and F."""

    def _args(self, *arrays):
        out = []
        for a in arrays:
            a = np.asarray(a, dtype=float)
            if a.shape != (self.n,):
                raise ValueError(
                    f"expected an array of shape ({self.n},), got shape "
                    f"{a.shape}")
            out.append(a)
        return out

    def friction(self, dq):
        """Joint friction torque F(dq), shape (n,) (zero without friction)."""
        (dq,) = self._args(dq)
        if self.friction_model is None:
            return np.zeros(self.n)
        return self.friction_model(dq)

    def bias(self, q, dq):
        """Return ``N(q, dq) + F(dq) = Vm dq + G + F``."""
        q, dq = self._args(q, dq)
        return self.coriolis(q, dq) @ dq + self.gravity(q) + self.friction(dq)

    def forward_dynamics(self, q, dq, tau, tau_d=None):
        """Joint accelerations ``M^-1 (tau - Vm dq - G - F - tau_d)``.

        Parameters
        ----------
        q, dq, tau : array_like, shape (n,)
            Joint angles (rad), rates (rad/s) and applied torques (N m).
        tau_d : array_like, shape (n,), optional
            Disturbance torque (N m), entering on the dynamics side (eq. 11).

        Returns
        -------
        ddq : ndarray, shape (n,)
        """
        q, dq, tau = self._args(q, dq, tau)
        rhs = tau - self.bias(q, dq)
        if tau_d is not None:
            rhs = rhs - self._args(tau_d)[0]
        return np.linalg.solve(self.inertia(q), rhs)

    def inverse_dynamics(self, q, dq, ddq):
        """Torques ``M ddq + Vm dq + G + F`` that produce ``ddq`` (no tau_d)."""
        q, dq, ddq = self._args(q, dq, ddq)
        return self.inertia(q) @ ddq + self.bias(q, dq)

    def jacobians(self, q, dq, tau, tau_d=None):
        """Derivatives of :meth:`forward_dynamics`.

        Returns ``(d ddq/dq, d ddq/d dq, d ddq/d tau)``, each ``(n, n)``.
        The derivative with respect to ``tau_d`` is minus the last one.
        This generic version uses :func:`numerical_jacobians` (central
        differences); models with closed forms override it.
        """
        return numerical_jacobians(self, q, dq, tau, tau_d)

    def energy(self, q, dq):
        """Kinetic plus potential energy (J), where the model defines it."""
        q, dq = self._args(q, dq)
        return 0.5 * dq @ self.inertia(q) @ dq + self.potential(q)

    def replace(self, **changes):
        """Return a copy of the model with some parameters changed.

        The keywords are those of the model's constructor.

        Examples
        --------
        >>> TwoLinkArm().replace(m2=0.8).m2
        0.8
        """
        kw = self._init_kwargs()
        unknown = set(changes) - set(kw)
        if unknown:
            raise TypeError(
                f"unknown {type(self).__name__} parameter(s) "
                f"{sorted(unknown)}; expected some of {sorted(kw)}")
        kw.update(changes)
        return type(self)(**kw)


def numerical_jacobians(model, q, dq, tau, tau_d=None, step=None):
    """Central-difference Jacobians of ``model.forward_dynamics``.

    The fallback for models that do not provide analytic Jacobians.  Each
    variable is perturbed by ``h = step * max(1, |v|)`` with the default
    ``step = eps**(1/3)`` (about 6e-6), the step that balances truncation
    and rounding error for central differences (error about ``eps**(2/3)``,
    i.e. 1e-10 relative for well-scaled models).

    Returns
    -------
    (d ddq/dq, d ddq/d dq, d ddq/d tau) : tuple of (n, n) arrays
    """
    n = model.n
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    tau = np.asarray(tau, dtype=float)
    td = np.zeros(n) if tau_d is None else np.asarray(tau_d, dtype=float)
    if step is None:
        step = np.finfo(float).eps ** (1 / 3)
    base = [q, dq, tau]
    out = []
    for which in range(3):
        J = np.empty((n, n))
        for j in range(n):
            h = step * max(1.0, abs(base[which][j]))
            args_p = [b.copy() for b in base]
            args_m = [b.copy() for b in base]
            args_p[which][j] += h
            args_m[which][j] -= h
            fp = model.forward_dynamics(*args_p, td)
            fm = model.forward_dynamics(*args_m, td)
            J[:, j] = (fp - fm) / (2 * h)
        out.append(J)
    return tuple(out)


@dataclass(frozen=True)
class TwoLinkArm(_ModelBase):
    """Planar two-link elbow arm of the paper's section 6 (SPEC §1).

    Point masses ``m1``, ``m2`` at the link tips, link lengths ``a1``,
    ``a2``, joint angles measured from the horizontal (so gravity acts
    through ``cos``).  The model is immutable; use :meth:`replace` for a
    changed payload.

    Parameters
    ----------
    m1, m2 : float, optional
        Link (tip) masses, kg (> 0).  Default 1.
    a1, a2 : float, optional
        Link lengths, m (> 0).  Default 1.
    g : float, optional
        Gravity, m/s^2 (>= 0).  Default 9.8.
    friction : Friction, optional
        Joint friction; default none (the paper's case).

    Notes
    -----
    ::

        M  = [[(m1+m2) a1^2 + m2 a2^2 + 2 m2 a1 a2 c2,  m2 a2^2 + m2 a1 a2 c2],
              [ m2 a2^2 + m2 a1 a2 c2,                   m2 a2^2           ]]
        Vm = m2 a1 a2 s2 [[-dq2, -(dq1 + dq2)], [dq1, 0]]
        G  = [(m1+m2) g a1 c1 + m2 g a2 c12,  m2 g a2 c12]

    With this ``Vm``, ``Mdot - 2 Vm`` is skew-symmetric (Definition 3).

    Examples
    --------
    >>> import numpy as np
    >>> arm = TwoLinkArm()
    >>> q, dq = np.array([0.3, -0.2]), np.array([0.1, 0.5])
    >>> tau = arm.inverse_dynamics(q, dq, [1.0, 2.0])
    >>> np.allclose(arm.forward_dynamics(q, dq, tau), [1.0, 2.0])
    True
    """

    m1: float = 1.0
    m2: float = 1.0
    a1: float = 1.0
    a2: float = 1.0
    g: float = 9.8
    friction_model: Friction | None = field(default=None)
    n: int = field(default=2, init=False)

    def __init__(self, m1=1.0, m2=1.0, a1=1.0, a2=1.0, g=9.8,
                 friction=None):
        set_ = object.__setattr__
        set_(self, 'm1', _positive('m1', m1))
        set_(self, 'm2', _positive('m2', m2))
        set_(self, 'a1', _positive('a1', a1))
        set_(self, 'a2', _positive('a2', a2))
        set_(self, 'g', _positive('g', g, allow_zero=True))
        set_(self, 'friction_model', _check_friction(friction, 2))
        set_(self, 'n', 2)

    def _init_kwargs(self):
        return dict(m1=self.m1, m2=self.m2, a1=self.a1, a2=self.a2, g=self.g,
                    friction=self.friction_model)

    # -- model terms -------------------------------------------------------
    def inertia(self, q):
        """Inertia matrix M(q), (2, 2)."""
        (q,) = self._args(q)
        m1, m2, a1, a2 = self.m1, self.m2, self.a1, self.a2
        c2 = math.cos(q[1])
        m12 = m2 * a2 * a2 + m2 * a1 * a2 * c2
        return np.array([
            [(m1 + m2) * a1 * a1 + m2 * a2 * a2 + 2 * m2 * a1 * a2 * c2, m12],
            [m12, m2 * a2 * a2]])

    def coriolis(self, q, dq):
        """Coriolis/centripetal matrix Vm(q, dq), (2, 2) (SPEC §1)."""
        q, dq = self._args(q, dq)
        h = self.m2 * self.a1 * self.a2 * math.sin(q[1])
        return h * np.array([[-dq[1], -(dq[0] + dq[1])], [dq[0], 0.0]])

    def gravity(self, q):
        """Gravity torque G(q), (2,)."""
        (q,) = self._args(q)
        c12 = math.cos(q[0] + q[1])
        g2 = self.m2 * self.g * self.a2 * c12
        return np.array([
            (self.m1 + self.m2) * self.g * self.a1 * math.cos(q[0]) + g2, g2])

    def potential(self, q):
        """Potential energy (J) of the two tip masses."""
        (q,) = self._args(q)
        y1 = self.a1 * math.sin(q[0])
        y2 = y1 + self.a2 * math.sin(q[0] + q[1])
        return self.g * (self.m1 * y1 + self.m2 * y2)

    def inertia_derivative(self, q):
        """``dM/dq_k`` stacked as an (n, n, n) array (index k first)."""
        (q,) = self._args(q)
        h = -self.m2 * self.a1 * self.a2 * math.sin(q[1])
        dM = np.zeros((2, 2, 2))
        dM[1] = h * np.array([[2.0, 1.0], [1.0, 0.0]])
        return dM

    def bias_jacobians(self, q, dq):
        """Derivatives of ``N + F = Vm dq + G + F``: ``(dN/dq, dN/d dq)``."""
        q, dq = self._args(q, dq)
        m1, m2, a1, a2, g = self.m1, self.m2, self.a1, self.a2, self.g
        s1, s2, c2 = math.sin(q[0]), math.sin(q[1]), math.cos(q[1])
        s12 = math.sin(q[0] + q[1])
        h = m2 * a1 * a2
        dq1, dq2 = dq
        g12 = m2 * g * a2 * s12
        dNdq = np.array([
            [-(m1 + m2) * g * a1 * s1 - g12,
             -h * (2 * dq1 * dq2 + dq2 * dq2) * c2 - g12],
            [-g12, h * dq1 * dq1 * c2 - g12]])
        dNddq = np.array([
            [-2 * h * dq2 * s2, -2 * h * (dq1 + dq2) * s2],
            [2 * h * dq1 * s2, 0.0]])
        if self.friction_model is not None:
            dNddq = dNddq + self.friction_model.derivative(dq)
        return dNdq, dNddq

    # -- fast paths ---------------------------------------------------------
    def forward_dynamics(self, q, dq, tau, tau_d=None):
        """Joint accelerations ``M^-1 (tau - Vm dq - G - F - tau_d)``.

        Closed-form 2 x 2 solve (no LAPACK call), the hot path of the plant.

        Parameters
        ----------
        q, dq, tau : array_like, shape (2,)
            Joint angles (rad), rates (rad/s) and applied torques (N m).
        tau_d : array_like, shape (2,), optional
            Disturbance torque (N m), on the dynamics side of eq. 11.

        Returns
        -------
        ddq : ndarray, shape (2,)
        """
        q1, q2 = _pair(q, 'q')
        dq1, dq2 = _pair(dq, 'dq')
        t1, t2 = _pair(tau, 'tau')
        if tau_d is not None:
            d1, d2 = _pair(tau_d, 'tau_d')
            t1 -= d1
            t2 -= d2
        m1, m2, a1, a2, g = self.m1, self.m2, self.a1, self.a2, self.g
        c2, s2 = math.cos(q2), math.sin(q2)
        c1, c12 = math.cos(q1), math.cos(q1 + q2)
        h = m2 * a1 * a2
        M11 = (m1 + m2) * a1 * a1 + m2 * a2 * a2 + 2 * h * c2
        M12 = m2 * a2 * a2 + h * c2
        M22 = m2 * a2 * a2
        N1 = -h * (2 * dq1 * dq2 + dq2 * dq2) * s2 \
            + (m1 + m2) * g * a1 * c1 + m2 * g * a2 * c12
        N2 = h * dq1 * dq1 * s2 + m2 * g * a2 * c12
        if self.friction_model is not None:
            F = self.friction_model(np.array([dq1, dq2]))
            N1 += F[0]
            N2 += F[1]
        b1, b2 = t1 - N1, t2 - N2
        det = M11 * M22 - M12 * M12
        return np.array([(M22 * b1 - M12 * b2) / det,
                         (M11 * b2 - M12 * b1) / det])

    def accel_kernel(self):
        """Check-free ``(q1, q2, dq1, dq2, t1, t2) -> (ddq1, ddq2)`` on
        Python floats, the arithmetic of :meth:`forward_dynamics` with the
        constants hoisted (bitwise equal); ``t = tau - tau_d``.  None with
        friction (use :meth:`forward_dynamics`)."""
        if self.friction_model is not None:
            return None
        m1, m2, a1, a2, g = self.m1, self.m2, self.a1, self.a2, self.g
        h = m2 * a1 * a2
        M11c = (m1 + m2) * a1 * a1 + m2 * a2 * a2
        M22 = m2 * a2 * a2
        g1, g2 = (m1 + m2) * g * a1, m2 * g * a2
        h2 = 2 * h
        sin, cos = math.sin, math.cos

        def accel(q1, q2, dq1, dq2, t1, t2):
            c2, s2 = cos(q2), sin(q2)
            c12 = cos(q1 + q2)
            M11 = M11c + h2 * c2
            M12 = M22 + h * c2
            N1 = -h * (2 * dq1 * dq2 + dq2 * dq2) * s2 + g1 * cos(q1) \
                + g2 * c12
            N2 = h * dq1 * dq1 * s2 + g2 * c12
            b1, b2 = t1 - N1, t2 - N2
            det = M11 * M22 - M12 * M12
            return (M22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det
        return accel

    def jacobians(self, q, dq, tau, tau_d=None):
        """Analytic derivatives of :meth:`forward_dynamics`.

        With ``ddq = M^-1 (tau - N - F - tau_d)``::

            d ddq/dq_k  = -M^-1 (dM/dq_k ddq + dN/dq_k)
            d ddq/d dq  = -M^-1 dN/d dq
            d ddq/d tau =  M^-1            (d ddq/d tau_d = -M^-1)

        Returns
        -------
        (d ddq/dq, d ddq/d dq, d ddq/d tau) : tuple of (2, 2) arrays
        """
        q, dq, tau = self._args(q, dq, tau)
        ddq = self.forward_dynamics(q, dq, tau, tau_d)
        Minv = np.linalg.inv(self.inertia(q))
        dNdq, dNddq = self.bias_jacobians(q, dq)
        dM = self.inertia_derivative(q)
        dMddq = np.einsum('kij,j->ik', dM, ddq)
        return -Minv @ (dMddq + dNdq), -Minv @ dNddq, Minv


def _pair(v, name):
    try:
        a, b = v
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must have shape (2,), got {np.shape(v)}") from None
    return float(a), float(b)


@dataclass(frozen=True)
class PlanarArm(_ModelBase):
    """Planar n-link arm with point masses at the link tips.

    The n-DOF generalisation of :class:`TwoLinkArm`: link k has length
    ``lengths[k]`` and a point mass ``masses[k]`` at its tip; joint angles
    are relative, the first measured from the horizontal.  M, Vm and G are
    derived from the tip kinematics (Jacobians ``J_k`` of the tip
    positions): ``M = sum_k m_k J_k^T J_k``, ``Vm`` from the Christoffel
    symbols of M (so ``Mdot - 2 Vm`` is skew-symmetric) and ``G = dP/dq``.
    Forward-dynamics Jacobians use the central-difference fallback
    (:func:`numerical_jacobians`).

    Parameters
    ----------
    masses, lengths : sequence of float
        Tip masses (kg, > 0) and link lengths (m, > 0), one per link.
    g : float, optional
        Gravity, m/s^2 (>= 0).
    friction : Friction, optional

    Examples
    --------
    >>> import numpy as np
    >>> arm2 = PlanarArm([1.0, 1.0], [1.0, 1.0])
    >>> q = np.array([0.4, -1.1])
    >>> np.allclose(arm2.inertia(q), TwoLinkArm().inertia(q))
    True
    """

    masses: tuple = (1.0, 1.0, 1.0)
    lengths: tuple = (1.0, 1.0, 1.0)
    g: float = 9.8
    friction_model: Friction | None = None
    n: int = field(default=3, init=False)

    def __init__(self, masses=(1.0, 1.0, 1.0), lengths=(1.0, 1.0, 1.0),
                 g=9.8, friction=None):
        masses = tuple(_positive(f'masses[{i}]', m)
                       for i, m in enumerate(np.atleast_1d(masses)))
        lengths = tuple(_positive(f'lengths[{i}]', a)
                        for i, a in enumerate(np.atleast_1d(lengths)))
        if len(masses) != len(lengths) or not masses:
            raise ValueError(
                f"masses and lengths must have the same non-zero length, got "
                f"{len(masses)} and {len(lengths)}")
        set_ = object.__setattr__
        set_(self, 'masses', masses)
        set_(self, 'lengths', lengths)
        set_(self, 'g', _positive('g', g, allow_zero=True))
        set_(self, 'n', len(masses))
        set_(self, 'friction_model', _check_friction(friction, len(masses)))

    def _init_kwargs(self):
        return dict(masses=self.masses, lengths=self.lengths, g=self.g,
                    friction=self.friction_model)

    def _kin(self, q):
        """Absolute angles, and the tip Jacobians J[k] (2 x n) and their
        derivatives H[k, l] = dJ[k]/dq_l."""
        n = self.n
        th = np.cumsum(q)
        a = np.asarray(self.lengths)
        du = np.stack([-np.sin(th), np.cos(th)])           # u'(theta_j)
        u = np.stack([np.cos(th), np.sin(th)])
        # dp_k/dq_i = sum_{j=i..k} a_j u'(th_j)
        J = np.zeros((n, 2, n))
        H = np.zeros((n, n, 2, n))
        for k in range(n):
            for i in range(k + 1):
                J[k, :, i] = (a[i:k + 1] * du[:, i:k + 1]).sum(axis=1)
                for l in range(k + 1):
                    j0 = max(i, l)
                    H[k, l, :, i] = -(a[j0:k + 1] * u[:, j0:k + 1]).sum(axis=1)
        return th, J, H

    def inertia(self, q):
        """Inertia matrix ``sum_k m_k J_k^T J_k``, (n, n)."""
        (q,) = self._args(q)
        _, J, _ = self._kin(q)
        m = np.asarray(self.masses)
        return np.einsum('k,kai,kaj->ij', m, J, J)

    def inertia_derivative(self, q):
        """``dM/dq_l`` stacked as (n, n, n), index l first."""
        (q,) = self._args(q)
        _, J, H = self._kin(q)
        m = np.asarray(self.masses)
        A = np.einsum('k,klai,kaj->lij', m, H, J)
        return A + A.transpose(0, 2, 1)

    def coriolis(self, q, dq):
        """Vm from the Christoffel symbols of M (Mdot - 2 Vm skew)."""
        q, dq = self._args(q, dq)
        dM = self.inertia_derivative(q)      # dM[i, a, b] = dM_ab / dq_i
        # c_ijk = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k); Vm_kj = c_ijk dq_i
        return 0.5 * (np.einsum('ikj,i->kj', dM, dq)
                      + np.einsum('jki,i->kj', dM, dq)
                      - np.einsum('kij,i->kj', dM, dq))

    def gravity(self, q):
        """Gravity torque ``dP/dq``, (n,)."""
        (q,) = self._args(q)
        _, J, _ = self._kin(q)
        m = np.asarray(self.masses)
        return self.g * np.einsum('k,ki->i', m, J[:, 1, :])

    def potential(self, q):
        """Potential energy (J) of the tip masses."""
        (q,) = self._args(q)
        th = np.cumsum(q)
        y = np.cumsum(np.asarray(self.lengths) * np.sin(th))
        return self.g * float(np.dot(self.masses, y))


def ThreeLinkArm(m=(1.0, 1.0, 1.0), a=(1.0, 1.0, 1.0), g=9.8,
                 friction=None):
    """Planar three-link arm: a :class:`PlanarArm` with three links.

    Parameters
    ----------
    m, a : sequence of three floats
        Tip masses (kg) and link lengths (m).
    g : float, optional
        Gravity, m/s^2.
    friction : Friction, optional

    Examples
    --------
    >>> ThreeLinkArm().n
    3
    """
    if len(np.atleast_1d(m)) != 3 or len(np.atleast_1d(a)) != 3:
        raise ValueError(
            f"ThreeLinkArm needs three masses and three lengths, got m={m!r}, "
            f"a={a!r}")
    return PlanarArm(m, a, g, friction)


def check_model(model, name='model'):
    """Raise TypeError unless ``model`` meets the :class:`Manipulator` protocol.

    Returns the number of joints.
    """
    missing = [attr for attr in ('n', 'inertia', 'coriolis', 'gravity',
                                 'friction', 'forward_dynamics',
                                 'inverse_dynamics')
               if not hasattr(model, attr)]
    if missing:
        raise TypeError(
            f"{name} must meet the nfblocks.Manipulator protocol; "
            f"{type(model).__name__} lacks {missing}")
    n = model.n
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{name}.n must be a positive integer, got {n!r}")
    return int(n)
