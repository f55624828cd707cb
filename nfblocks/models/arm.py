"""Rigid manipulator models (the paper's eq. 11).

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

The manipulator equation is

    tau = M(q) ddq + Vm(q, dq) dq + G(q) + F(dq) + tau_d          (11)

where ``tau_d`` is a disturbance torque on the dynamics side.  The paper
prints ``[dx3 dx4]^T = -M^-1 (N + tau)``; that sign is a typo, and the plant
here is ``ddq = M^-1 (tau - N - F(dq) - tau_d)``.

The bundled models are planar chains of point masses, :class:`PlanarArm`
(any number of links) and its two-link case :class:`TwoLinkArm`, the arm of
the paper's section 6.  Their physics is written once, as the loop kernels
of :mod:`nfblocks.models.kernels` (numba-compiled when numba is installed);
every method here calls them, and ``model.kernel_params()`` hands the
blocks the same numbers.  They also provide analytic forward-dynamics
Jacobians, ``jacobians(q, dq, tau, tau_d=None)``; for other models
:func:`numerical_jacobians` gives central differences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from . import kernels as _k
from .._checks import floats, integer, real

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


#: Largest condition number of ``M(q)`` a planar arm is built with.
_MAX_INERTIA_COND = 1e12


def _frozen(arr, dtype=float):
    """A read-only C-contiguous copy of ``arr`` as ``dtype``."""
    arr = np.array(arr, dtype=dtype, order='C')
    arr.setflags(write=False)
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
            value = getattr(self, name)
            try:
                v = np.asarray(value)
                ok = v.dtype.kind in 'iuf'
                v = v.astype(float)
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise TypeError(
                    f"Friction {name} must be a number or an array of "
                    f"numbers, got {value!r}") from None
            if not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(
                    f"Friction {name} must be finite and >= 0, got "
                    f"{value!r}")
        real('Friction smoothing', self.smoothing, positive=True)

    def __call__(self, dq):
        dq = np.asarray(dq, dtype=float)
        return (np.asarray(self.viscous) * dq
                + np.asarray(self.coulomb) * np.tanh(dq / self.smoothing))

    def derivative(self, dq):
        """Return ``dF/d(dq)`` as a diagonal matrix."""
        dq = np.asarray(dq, dtype=float)
        c = np.asarray(self.coulomb, dtype=float)
        z = np.abs(dq / self.smoothing)
        sech2 = 4 * np.exp(-2 * z) / (1 + np.exp(-2 * z)) ** 2
        d = np.asarray(self.viscous) + c / self.smoothing * sech2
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


def _friction_params(friction, n):
    """The kernel parameters viscous, coulomb, smoothing of ``friction``."""
    f = friction if friction is not None else Friction()
    return dict(viscous=_frozen(np.broadcast_to(
                    np.asarray(f.viscous, dtype=float), (n,))),
                coulomb=_frozen(np.broadcast_to(
                    np.asarray(f.coulomb, dtype=float), (n,))),
                smoothing=float(f.smoothing))


def _rebuild_model(cls, kwargs):
    return cls(**kwargs)


class _ArmModel:
    """The value semantics, argument checks and kernel calls that
    :class:`PlanarArm` and :class:`~nfblocks.SerialArm` share.

    A subclass defines ``n``, ``_init_kwargs()`` (its constructor's
    keywords), ``_key()`` (what equality and the hash compare), the kernel
    module ``_kernels``, the kernel parameters ``_kp`` and ``_dargs`` (the
    kernels' arguments between the state and the output).
    """

    # -- value semantics ------------------------------------------------------
    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is immutable; use "
                             f"replace()")

    def __delattr__(self, name):
        raise AttributeError(f"{type(self).__name__} is immutable")

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self):
        return hash((type(self).__name__,) + self._key())

    def _changed(self, changes):
        """The constructor keywords with ``changes`` (TypeError if unknown)."""
        kw = self._init_kwargs()
        unknown = set(changes) - set(kw)
        if unknown:
            raise TypeError(
                f"unknown {type(self).__name__} parameter(s) "
                f"{sorted(unknown)}; expected some of {sorted(kw)}")
        kw.update(changes)
        return kw

    # -- arguments ------------------------------------------------------------
    def _vec(self, name, value):
        """``value`` as a new float array of shape (n,), finite; errors
        name it."""
        a = floats(name, value)
        if a.shape != (self.n,):
            raise ValueError(f"{name} must have shape ({self.n},), got shape "
                             f"{a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{name} must be finite, got {value!r}")
        return a

    def _forward_args(self, q, dq, tau, tau_d):
        """``q, dq, tau, tau_d`` checked (``tau_d`` zeros when None)."""
        q, dq, tau = (self._vec('q', q), self._vec('dq', dq),
                      self._vec('tau', tau))
        td = np.zeros(self.n) if tau_d is None else self._vec('tau_d', tau_d)
        return q, dq, tau, td

    # -- dynamics through the kernels ----------------------------------------
    def friction(self, dq):
        """Joint friction torque ``F(dq)`` (zero without friction).

        Parameters
        ----------
        dq : array_like, shape (n,)
            Joint rates.

        Returns
        -------
        ndarray, shape (n,)
        """
        dq = self._vec('dq', dq)
        F = np.empty(self.n)
        kp = self._kp
        self._kernels.friction(dq, kp['viscous'], kp['coulomb'],
                               kp['smoothing'], F)
        return F

    def _bias(self, q, dq):
        """``Vm dq + G + F``, (n,)."""
        q, dq = self._vec('q', q), self._vec('dq', dq)
        N = np.empty(self.n)
        self._kernels.bias(q, dq, *self._dargs, N)
        return N

    def _forward_dynamics(self, q, dq, tau, tau_d):
        """``M^-1 (tau - Vm dq - G - F - tau_d)``, (n,)."""
        q, dq, tau, td = self._forward_args(q, dq, tau, tau_d)
        ddq = np.empty(self.n)
        self._kernels.forward_dynamics(q, dq, tau, td, *self._dargs, ddq)
        return ddq

    def _inverse_dynamics(self, q, dq, ddq):
        """``M ddq + Vm dq + G + F``, (n,)."""
        q, dq, ddq = (self._vec('q', q), self._vec('dq', dq),
                      self._vec('ddq', ddq))
        tau = np.empty(self.n)
        self._kernels.inverse_dynamics(q, dq, ddq, *self._dargs, tau)
        return tau


class PlanarArm(_ArmModel):
    """Planar n-link arm with point masses at the link tips.

    Link k has length ``lengths[k]`` and a point mass ``masses[k]`` at its
    tip; joint angles are relative, the first measured from the horizontal
    (so gravity acts through ``cos`` for joint 1).  With ``J_k`` the
    Jacobian of tip k's position: ``M = sum_k m_k J_k^T J_k``, ``Vm`` from
    the Christoffel symbols of M (so ``Mdot - 2 Vm`` is skew-symmetric),
    ``G = dP/dq`` and ``F = viscous dq + coulomb tanh(dq / smoothing)``.
    Every method calls the kernels of :mod:`nfblocks.models.kernels`;
    :meth:`jacobians` is analytic.  The model is immutable; use
    :meth:`replace` for a changed payload.

    Parameters
    ----------
    masses, lengths : sequence of float
        Tip masses (kg, > 0) and link lengths (m, > 0), one per link.
    g : float, optional
        Gravity, m/s^2 (>= 0).
    friction : Friction, optional
        Joint friction; default none.

    Examples
    --------
    >>> import numpy as np
    >>> arm2 = PlanarArm([1.0, 1.0], [1.0, 1.0])
    >>> q = np.array([0.4, -1.1])
    >>> np.allclose(arm2.inertia(q), TwoLinkArm().inertia(q))
    True
    >>> arm2.kernel_params()['masses']
    array([1., 1.])
    """

    _kernels = _k

    def __init__(self, masses=(1.0, 1.0, 1.0), lengths=(1.0, 1.0, 1.0),
                 g=9.8, friction=None):
        masses = self._links('masses', masses)
        lengths = self._links('lengths', lengths)
        if len(masses) != len(lengths) or not masses:
            raise ValueError(
                f"masses and lengths must have the same non-zero length, got "
                f"{len(masses)} and {len(lengths)}")
        self._setup(masses, lengths, real('g', g, nonnegative=True),
                    friction)

    @staticmethod
    def _links(name, values):
        if isinstance(values, (str, bytes)):
            raise TypeError(f"{name} must be a sequence of numbers, got "
                            f"{values!r}")
        if isinstance(values, np.ndarray):
            values = values.reshape(-1).tolist() if values.dtype.kind in \
                'iuf' else list(values.reshape(-1))
        elif not hasattr(values, '__len__'):
            values = [values]
        return tuple(real(f'{name}[{i}]', v, positive=True)
                     for i, v in enumerate(values))

    def _setup(self, masses, lengths, g, friction):
        n = len(masses)
        friction = _check_friction(friction, n)
        set_ = object.__setattr__
        set_(self, 'masses', tuple(masses))
        set_(self, 'lengths', tuple(lengths))
        set_(self, 'g', g)
        set_(self, 'n', n)
        set_(self, 'friction_model', friction)
        kp = dict(masses=_frozen(masses), lengths=_frozen(lengths), g=g,
                  **_friction_params(friction, n))
        set_(self, '_kp', kp)
        set_(self, '_dargs', (kp['masses'], kp['lengths'], g, kp['viscous'],
                              kp['coulomb'], kp['smoothing']))
        self._check_inertia()

    def _check_inertia(self):
        """Refuse masses and lengths whose ``M(q)`` is singular in floating
        point (one many orders of magnitude below the others): its inverse,
        and so the dynamics, would be infinite.  Checked at ``q = 0`` (the
        stretched arm) and at every joint at 90 degrees."""
        for q in (np.zeros(self.n), np.full(self.n, 0.5 * math.pi)):
            cond = np.linalg.cond(self.inertia(q))
            if not cond < _MAX_INERTIA_COND:
                raise ValueError(
                    f"{type(self).__name__}: the inertia matrix M(q) is "
                    f"singular at q = {q.tolist()} (condition number "
                    f"{cond:.3g}): a mass or length is too small beside the "
                    f"others (masses {list(self.masses)}, lengths "
                    f"{list(self.lengths)})")

    # -- value semantics ------------------------------------------------------
    def _init_kwargs(self):
        return dict(masses=self.masses, lengths=self.lengths, g=self.g,
                    friction=self.friction_model)

    def _key(self):
        kp = self._kp
        return (kp['masses'].tobytes(), kp['lengths'].tobytes(), kp['g'],
                kp['viscous'].tobytes(), kp['coulomb'].tobytes(),
                kp['smoothing'])

    def __repr__(self):
        args = ', '.join(f'{k}={v!r}' for k, v in self._init_kwargs().items())
        return f'{type(self).__name__}({args})'

    def __reduce__(self):
        return (_rebuild_model, (type(self), self._init_kwargs()))

    def replace(self, **changes):
        """Return a copy of the model with some parameters changed.

        The keywords are those of the model's constructor.

        Examples
        --------
        >>> TwoLinkArm().replace(m2=0.8).m2
        0.8
        """
        return type(self)(**self._changed(changes))

    def kernel_params(self):
        """The numbers the kernels (and the blocks) read.

        Returns
        -------
        dict
            ``{'masses': (n,), 'lengths': (n,), 'g': float, 'viscous': (n,),
            'coulomb': (n,), 'smoothing': float}`` (read-only arrays;
            zero friction and ``smoothing = 1e-2`` without friction).
        """
        return dict(self._kp)

    # -- model terms ------------------------------------------------------------
    def joint_positions(self, q):
        """Forward kinematics: the base, the joints and the tip, in the
        plane of the arm.

        With the absolute link angles ``th_j = q_0 + ... + q_j`` (the joint
        angles are relative, the first measured from the horizontal) the
        end of link ``k`` is at ``p_k = sum_{j <= k} lengths[j] (cos th_j,
        sin th_j)``; ``y`` points up, against gravity.  The angles come
        from the chain kernel :func:`~nfblocks.models.kernels.chain_tables`
        that every dynamics term is built on.

        Parameters
        ----------
        q : array_like, shape (n,) or (K, n)
            Joint angles (rad): one configuration or a batch of ``K``.

        Returns
        -------
        ndarray, shape (n + 1, 2) or (K, n + 1, 2)
            Row 0 is the base ``(0, 0)``, row ``k + 1`` the end of link
            ``k`` (the last row is the tip), in metres.

        Examples
        --------
        >>> import numpy as np
        >>> arm = TwoLinkArm(a1=1.0, a2=0.5)
        >>> arm.joint_positions([np.pi / 2, -np.pi / 2]).round(12) + 0.0
        array([[0. , 0. ],
               [0. , 1. ],
               [0.5, 1. ]])
        >>> arm.joint_positions(np.zeros((3, 2))).shape   # a batch
        (3, 3, 2)
        """
        try:
            a = np.array(q, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"q must be an array of {self.n} numbers (or "
                            f"of rows of them), got {q!r}") from None
        if a.ndim not in (1, 2) or a.shape[-1] != self.n:
            raise ValueError(f"q must have shape ({self.n},) or (K, "
                             f"{self.n}), got shape {a.shape}")
        rows = np.ascontiguousarray(a.reshape(-1, self.n))
        masses, lengths = self._kp['masses'], self._kp['lengths']
        T = np.empty((2, self.n, self.n))
        V = np.empty((6, self.n))
        cs = np.empty((2, rows.shape[0], self.n))    # cos th_j, sin th_j
        for k in range(rows.shape[0]):
            _k.chain_tables(rows[k], masses, lengths, T, V)
            cs[0, k] = V[2]
            cs[1, k] = V[3]
        out = np.zeros((rows.shape[0], self.n + 1, 2))
        out[:, 1:, 0] = np.cumsum(lengths * cs[0], axis=1)
        out[:, 1:, 1] = np.cumsum(lengths * cs[1], axis=1)
        return out[0] if a.ndim == 1 else out

    def inertia(self, q):
        """Inertia matrix ``M(q) = sum_k m_k J_k^T J_k``, (n, n)."""
        q = self._vec('q', q)
        M = np.empty((self.n, self.n))
        _k.inertia(q, self._kp['masses'], self._kp['lengths'], M)
        return M

    def inertia_derivative(self, q):
        """``dM/dq_k`` stacked as an (n, n, n) array (index k first)."""
        q = self._vec('q', q)
        dM = np.empty((self.n, self.n, self.n))
        _k.inertia_derivative(q, self._kp['masses'], self._kp['lengths'], dM)
        return dM

    def coriolis(self, q, dq):
        """Coriolis/centripetal matrix ``Vm(q, dq)``, (n, n), from the
        Christoffel symbols of M (``Mdot - 2 Vm`` skew-symmetric)."""
        q, dq = self._vec('q', q), self._vec('dq', dq)
        Vm = np.empty((self.n, self.n))
        _k.coriolis(q, dq, self._kp['masses'], self._kp['lengths'], Vm)
        return Vm

    def gravity(self, q):
        """Gravity torque ``G(q) = dP/dq``, (n,)."""
        q = self._vec('q', q)
        G = np.empty(self.n)
        _k.gravity(q, self._kp['masses'], self._kp['lengths'], self.g, G)
        return G

    def potential(self, q):
        """Potential energy (J) of the tip masses."""
        q = self._vec('q', q)
        return float(_k.potential(q, self._kp['masses'], self._kp['lengths'],
                                  self.g))

    def energy(self, q, dq):
        """Kinetic plus potential energy (J)."""
        q, dq = self._vec('q', q), self._vec('dq', dq)
        return float(_k.energy(q, dq, self._kp['masses'],
                               self._kp['lengths'], self.g))

    def bias(self, q, dq):
        """Return ``N(q, dq) + F(dq) = Vm dq + G + F``, (n,)."""
        return self._bias(q, dq)

    def bias_jacobians(self, q, dq):
        """Derivatives of ``N + F = Vm dq + G + F``: ``(dN/dq, dN/d dq)``,
        (n, n) each."""
        q, dq = self._vec('q', q), self._vec('dq', dq)
        dNdq = np.empty((self.n, self.n))
        dNddq = np.empty((self.n, self.n))
        _k.bias_jacobians(q, dq, *self._dargs, dNdq, dNddq)
        return dNdq, dNddq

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
        return self._forward_dynamics(q, dq, tau, tau_d)

    def inverse_dynamics(self, q, dq, ddq):
        """Torques ``M ddq + Vm dq + G + F`` that produce ``ddq`` (no tau_d)."""
        return self._inverse_dynamics(q, dq, ddq)

    def jacobians(self, q, dq, tau, tau_d=None):
        """Analytic derivatives of :meth:`forward_dynamics`.

        With ``ddq = M^-1 (tau - N - F - tau_d)``::

            d ddq/dq_k  = -M^-1 (dM/dq_k ddq + dN/dq_k)
            d ddq/d dq  = -M^-1 dN/d dq
            d ddq/d tau =  M^-1            (d ddq/d tau_d = -M^-1)

        Returns
        -------
        (d ddq/dq, d ddq/d dq, d ddq/d tau) : tuple of (n, n) arrays
        """
        q, dq, tau, td = self._forward_args(q, dq, tau, tau_d)
        J = np.empty((3, self.n, self.n))
        _k.forward_jacobians(q, dq, tau, td, *self._dargs, J[0], J[1], J[2])
        return J[0], J[1], J[2]


class TwoLinkArm(PlanarArm):
    """Planar two-link elbow arm of the paper's section 6.

    A :class:`PlanarArm` with two links: point masses ``m1``, ``m2`` at the
    link tips, link lengths ``a1``, ``a2``, joint angles measured from the
    horizontal (so gravity acts through ``cos``).  The model is immutable;
    use :meth:`replace` for a changed payload.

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
    The general chain kernels evaluate, for two links (``c2 = cos q2``,
    ``s2 = sin q2``, ``c1 = cos q1``, ``c12 = cos(q1 + q2)``)::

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
    >>> arm.replace(m2=0.8)
    TwoLinkArm(m1=1.0, m2=0.8, a1=1.0, a2=1.0, g=9.8, friction=None)
    """

    def __init__(self, m1=1.0, m2=1.0, a1=1.0, a2=1.0, g=9.8,
                 friction=None):
        self._setup(tuple(real(k, v, positive=True)
                          for k, v in (('m1', m1), ('m2', m2))),
                    tuple(real(k, v, positive=True)
                          for k, v in (('a1', a1), ('a2', a2))),
                    real('g', g, nonnegative=True), friction)

    m1 = property(lambda self: self.masses[0], doc="Mass at tip 1, kg.")
    m2 = property(lambda self: self.masses[1], doc="Mass at tip 2, kg.")
    a1 = property(lambda self: self.lengths[0], doc="Length of link 1, m.")
    a2 = property(lambda self: self.lengths[1], doc="Length of link 2, m.")

    def _init_kwargs(self):
        return dict(m1=self.m1, m2=self.m2, a1=self.a1, a2=self.a2, g=self.g,
                    friction=self.friction_model)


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
    n = integer(f'{name}.n', n, minimum=1)
    return int(n)
