"""Lewis's one-layer neural-network estimator (the baseline of section 6).

``f_hat = W^T phi(x)`` (eq. 2) with ``dW/dt = F phi(x) r^T`` (eq. 38; Lewis,
Jagannathan & Yesildirek 1999, the paper's [13]), ``phi`` first-order
sigmoids of the ``5 n`` inputs ``x`` of eq. (17).

* :class:`OneLayerNN` -- the immutable model (pure functions of
  ``(W, x, r)`` and their analytic Jacobians);
* :func:`nn_estimator` -- the ``control.NonlinearIOSystem`` factory, with
  the same ports as the NFN estimator.
"""

import numbers

import numpy as np

from .regressors import _default_terms, _gains
from .nfn import _wrap

__all__ = ['OneLayerNN', 'nn_estimator']


def _check_n(n):
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"n must be a positive integer (number of joints), "
                         f"got {n!r}")
    return int(n)


class OneLayerNN:
    """One-layer NN model: ``f_hat = W^T phi(x)``, ``dW/dt = F phi r^T``.

    Parameters
    ----------
    n : int
        Number of joints (outputs); default 2.
    F : float or array_like, shape (n,)
        Adaptation gain, ``F = diag{F_1..F_n}`` acting on the columns of
        ``W`` (eq. 38).  Section 6: ``F = diag{50, 50}``, i.e. 50.
    terms : SigmoidTerms, optional
        The basis ``phi`` over ``5 n`` inputs.  Default: first order,
        ``SigmoidTerms.first_order(5 n, *sigmoid)`` (``L = 5 n``).
    sigmoid : (a, beta, gamma), optional
        Sigmoid of the default basis (eq. 7); default ``(0.6, 0.5, 0.4)``
        (section 6).  Refused together with `terms`.

    Attributes
    ----------
    n, L, nx, nstates : int
        Joints, basis size, ``5 n``, ``L * n``.
    shape : tuple
        ``(L, n)``: ``W[l, i]`` multiplies ``phi_l`` in ``f_hat_i``.
    F : ndarray, shape (n,), read-only
    terms : SigmoidTerms

    Readings
    --------
    ``F`` is taken diagonal (one gain per column of ``W``,
    equivalently per joint): the paper's ``F = diag{50, 50}`` has two
    entries for a ``10 x 2`` weight matrix, so it cannot be the ``L x L``
    matrix of Lewis's ``F phi r^T``; for ``F = f I`` both readings agree
    (``dW/dt = f phi r^T``).  In general we compute
    ``dW[l, i]/dt = F_i phi_l r_i``, i.e. ``phi r^T F``.
    """

    __slots__ = ('_n', '_F', '_terms')

    def __init__(self, n=2, F=50.0, terms=None, *, sigmoid=None):
        n = _check_n(n)
        F = _gains('F', F, n)
        terms = _default_terms(terms, sigmoid, 5 * n, (0.6, 0.5, 0.4))
        object.__setattr__(self, '_n', n)
        object.__setattr__(self, '_F', F)
        object.__setattr__(self, '_terms', terms)

    n = property(lambda self: self._n)
    F = property(lambda self: self._F)
    terms = property(lambda self: self._terms)
    L = property(lambda self: self._terms.nterms)
    nx = property(lambda self: 5 * self._n)
    nstates = property(lambda self: self._terms.nterms * self._n)
    shape = property(lambda self: (self._terms.nterms, self._n))

    @property
    def state_names(self):
        """``['W[0,0]', 'W[0,1]', ...]``: ``W[l,i]`` in C order."""
        return [f'W[{l},{i}]' for l in range(self.L) for i in range(self._n)]

    def __setattr__(self, name, value):
        raise AttributeError("OneLayerNN is immutable")

    def __delattr__(self, name):
        raise AttributeError("OneLayerNN is immutable")

    def __reduce__(self):
        return (OneLayerNN, (self._n, np.array(self._F), self._terms))

    def __repr__(self):
        return f"<OneLayerNN n={self._n} L={self.L}>"

    def weights(self, W):
        """``W`` (flat or shaped) as an ``(L, n)`` array."""
        W = np.asarray(W, dtype=float)
        if W.shape != self.shape:
            if W.size != self.nstates:
                raise ValueError(f"W must have shape {self.shape} or "
                                 f"({self.nstates},), got {W.shape}")
            W = W.reshape(self.shape)
        return W

    def output(self, W, x):
        """``f_hat = W^T phi(x)`` (eq. 2), shape (n,)."""
        return self._terms(x) @ self.weights(W)

    def update(self, W, x, r):
        """``dW/dt = F phi(x) r^T`` (eq. 38), shape (L, n)."""
        r = np.asarray(r, dtype=float)
        return self._terms(x)[:, None] * (self._F * r)[None, :]

    def kernels(self):
        """Check-free ``(output(w, x), update(w, x, r), both(w, x, r))``
        on flat weights (the block's hot path; same values as
        :meth:`output` and :meth:`update`; ``both`` gives the pair with
        the regressor formed once)."""
        terms, F, shape = self._terms.kernel(), self._F, self.shape

        def output(w, x):
            return terms(x) @ w.reshape(shape)

        def update(w, x, r):
            return (terms(x)[:, None] * (F * r)[None, :]).reshape(-1)

        def both(w, x, r):
            s = terms(x)
            return (s @ w.reshape(shape),
                    (s[:, None] * (F * r)[None, :]).reshape(-1))
        return output, update, both

    def output_jacobian(self, W, x):
        """``C = d f_hat/d W`` (n, L n) and ``Dx = d f_hat/d x`` (n, nx)."""
        W = self.weights(W)
        phi = self._terms(x)
        n = self._n
        C = phi[None, :, None] * np.eye(n)[:, None, :]       # [i, l, j]
        return C.reshape(n, self.nstates), W.T @ self._terms.jacobian(x)

    def update_jacobian(self, W, x, r):
        """``A`` (zero), ``Bx = d dW/d x`` and ``Br = d dW/d r``."""
        r = np.asarray(r, dtype=float)
        phi = self._terms(x)
        J = self._terms.jacobian(x)
        n, N = self._n, self.nstates
        Bx = (J[:, None, :] * (self._F * r)[None, :, None]).reshape(N, self.nx)
        Br = (phi[:, None, None] * (self._F[:, None] * np.eye(n))[None]
              ).reshape(N, n)
        return np.zeros((N, N)), Bx, Br


def nn_estimator(n=2, F=50.0, terms=None, *, sigmoid=None, W0=None,
                 name='nn', inputs=None, outputs=None):
    r"""Lewis's one-layer NN estimator block (eqs. 2, 38).

    Same ports as :func:`nfblocks.blocks.nfn.nfn_estimator`, so the two are
    interchangeable in a loop.

    Parameters
    ----------
    n, F, terms, sigmoid
        As in :class:`OneLayerNN` (defaults: 2 joints, ``F = 50``, first
        order sigmoids with ``(a, beta, gamma) = (0.6, 0.5, 0.4)``).
    W0 : array_like, shape (L, n) or (L*n,), optional
        Initial weights, default zeros; ``sys.x0`` holds them flat.
    name : str, optional
        System name, default ``'nn'``.
    inputs, outputs : list of str, optional
        Override the port names (same count and order as below).

    Returns
    -------
    sys : control.NonlinearIOSystem
        With ``sys.model`` (the :class:`OneLayerNN`), ``sys.x0`` and
        ``sys.jacobian(t, x, u) -> (A, B, C, D)``.

    Notes
    -----
    ==========  ===================  ======================================
    kind        name                 meaning (paper eq.)
    ==========  ===================  ======================================
    input       ``x[k]``, k < 5n     regressor input, eq. (17)
    input       ``r[i]``             filtered error, eq. (14)
    output      ``fhat[i]``          ``sum_l W[l,i] phi_l(x)``, eq. (2)
    state       ``W[l,i]``           ``dW/dt = F phi r^T``, eq. (38)
    parameter   `F`                  adaptation gain, eq. (38)
    parameter   `terms`, `sigmoid`   basis ``phi``, eqs. (6), (7)
    ==========  ===================  ======================================

    Examples
    --------
    >>> import numpy as np
    >>> from nfblocks.blocks.nn import nn_estimator
    >>> est = nn_estimator()
    >>> est.nstates, est.ninputs, est.noutputs, est.state_labels[1]
    (20, 12, 2, 'W[0,1]')
    >>> u = np.concatenate([np.zeros(10), [1.0, 2.0]])
    >>> dW = est.dynamics(0, est.x0, u).reshape(10, 2)
    >>> dW[0].round(12)  # F phi_0(0) r^T, phi_0(0) = 0.6/2 - 0.4 = -0.1
    array([ -5., -10.])
    """
    model = OneLayerNN(n, F, terms, sigmoid=sigmoid)
    return _wrap(model, W0, name, inputs, outputs, model.state_names)
