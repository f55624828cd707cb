"""Lewis's one-layer neural-network estimator (the baseline of section 6).

``f_hat = W^T phi(x)`` (eq. 2) with ``dW/dt = F phi(x) r^T`` (eq. 38; Lewis,
Jagannathan & Yesildirek 1999, the paper's [13]), ``phi`` first-order
sigmoids of the ``5 n`` inputs ``x`` of eq. (17).

* :func:`nn_estimator` -- the block, an :class:`NNEstimator`, with the
  same ports as the NFN estimator and the run-time param ``F``; its
  kernels (:func:`nn_output`, :func:`nn_update`) are the law, written
  once;
* :class:`OneLayerNN` -- the immutable model (output and update calling
  the kernels, their analytic Jacobians); ``NNEstimator.model`` (and
  :func:`nn_model`) gives a block's model for a params dict.
"""

import numpy as np

from .._checks import integer
from ._block import param, _tuple_type
from ._util import VectorConvert
from .kinds import EstimatorBlock
from .regressors import (_default_terms, _estimator_ports, _gains,
                         _terms_values, sigmoid_terms,
                         terms_constants, terms_from_constants)

__all__ = ['OneLayerNN', 'NNEstimator', 'nn_estimator', 'nn_model',
           'nn_output', 'nn_update']


def _check_n(n):
    return integer('n', n, minimum=1, meaning='the number of joints')


def nn_output(t, x, u, p, y):
    """Output kernel, eq. (2): ``y_i = sum_l W[l, i] phi_l(u[:5n])``
    (``x`` the flat weights, C order of ``(L, n)``)."""
    n, L = p.n, p.L
    s = np.empty(L)
    sigmoid_terms(u, p.terms_first, p.terms_gather, p.terms_ptr, p.terms_idx,
                  p.terms_exp, p.terms_ninputs, p.terms_a, p.terms_beta,
                  p.terms_gamma, s)
    for i in range(n):
        y[i] = 0.0
    for l in range(L):
        sl = s[l]
        for i in range(n):
            y[i] += x[l * n + i] * sl


def nn_update(t, x, u, p, dx):
    """Update kernel, eq. (38) with diagonal ``F``: ``dW[l, i]/dt = F_i
    phi_l r_i`` (``u = [x, r]``)."""
    n, L, nx = p.n, p.L, p.nx
    F = p.F
    s = np.empty(L)
    sigmoid_terms(u, p.terms_first, p.terms_gather, p.terms_ptr, p.terms_idx,
                  p.terms_exp, p.terms_ninputs, p.terms_a, p.terms_beta,
                  p.terms_gamma, s)
    for l in range(L):
        sl = s[l]
        for i in range(n):
            dx[l * n + i] = sl * (F[i] * u[nx + i])


def _output_jac(w, x, p, terms):
    n, L = p.n, p.L
    W = np.asarray(w, dtype=float).reshape(L, n)
    phi = _terms_values(x, p)
    C = phi[None, :, None] * np.eye(n)[:, None, :]       # [i, l, j]
    return C.reshape(n, L * n), W.T @ terms.jacobian(np.asarray(x[:p.nx]))


def _update_jac(w, u, p, terms):
    n, L, nx = p.n, p.L, p.nx
    F = np.asarray(p.F)
    r = np.asarray(u[nx:nx + n])
    phi = _terms_values(u, p)
    J = terms.jacobian(np.asarray(u[:nx]))
    N = L * n
    Bx = (J[:, None, :] * (F * r)[None, :, None]).reshape(N, nx)
    Br = (phi[:, None, None] * (F[:, None] * np.eye(n))[None]).reshape(N, n)
    return np.zeros((N, N)), Bx, Br


def _nn_jacobian(t, x, u, p):
    """Block Jacobian ``(A, B, C, D)`` with the params of ``p``."""
    terms = terms_from_constants(p)
    n = p.n
    A, Bx, Br = _update_jac(x, u, p, terms)
    C, Dx = _output_jac(x, u, p, terms)
    return A, np.hstack([Bx, Br]), C, np.hstack([Dx, np.zeros((n, n))])


_F_DOC = 'adaptation gain F_i > 0 per joint (F = diag{F_i}), eq. (38)'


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

    __slots__ = ('_n', '_F', '_terms', '_specs', '_constants', '_p')

    def __init__(self, n=2, F=50.0, terms=None, *, sigmoid=None):
        n = _check_n(n)
        F = _gains('F', F, n)
        terms = _default_terms(terms, sigmoid, 5 * n, (0.6, 0.5, 0.4))
        specs = {'F': param(F, VectorConvert('F', n, positive=True), _F_DOC)}
        constants = dict(terms_constants(terms), n=n, L=int(terms.nterms),
                         nx=5 * n)
        fields = tuple(specs) + tuple(constants)
        vals = [F] + [_freeze(c) for c in constants.values()]
        s = object.__setattr__
        s(self, '_n', n)
        s(self, '_F', F)
        s(self, '_terms', terms)
        s(self, '_specs', specs)
        s(self, '_constants', constants)
        s(self, '_p', _tuple_type(fields)(*vals))

    n = property(lambda self: self._n)
    F = property(lambda self: self._F)
    terms = property(lambda self: self._terms)
    L = property(lambda self: self._terms.nterms)
    nx = property(lambda self: 5 * self._n)
    nstates = property(lambda self: self._terms.nterms * self._n)
    shape = property(lambda self: (self._terms.nterms, self._n))

    @property
    def params(self):
        """``{'F': F}``: the block params."""
        return {'F': self._F}

    @property
    def state_names(self):
        """``['W[0,0]', 'W[0,1]', ...]``: ``W[l,i]`` in C order."""
        return [f'W[{l},{i}]' for l in range(self.L) for i in range(self._n)]

    def with_params(self, params=None):
        """This model with ``F`` replaced when ``params`` has it (other
        names are ignored); ``self`` otherwise."""
        if not params or 'F' not in params:
            return self
        return OneLayerNN(self._n, params['F'], self._terms)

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

    def _vec(self, v, size, name):
        v = np.ascontiguousarray(v, dtype=float).reshape(-1)
        if v.size != size:
            raise ValueError(f"{name} must have {size} entries, got "
                             f"{v.size}")
        return v

    def _w(self, W):
        return np.ascontiguousarray(self.weights(W)).reshape(-1)

    def _u(self, x, r):
        return np.concatenate([self._vec(x, self.nx, 'x'),
                               self._vec(r, self._n, 'r')])

    def output(self, W, x):
        """``f_hat = W^T phi(x)`` (eq. 2), shape (n,) (calls
        :func:`nn_output`)."""
        y = np.empty(self._n)
        nn_output(0.0, self._w(W), self._vec(x, self.nx, 'x'), self._p, y)
        return y

    def update(self, W, x, r):
        """``dW/dt = F phi(x) r^T`` (eq. 38), shape (L, n) (calls
        :func:`nn_update`)."""
        dw = np.empty(self.nstates)
        nn_update(0.0, self._w(W), self._u(x, r), self._p, dw)
        return dw.reshape(self.shape)

    def output_jacobian(self, W, x, params=None):
        """``C = d f_hat/d W`` (n, L n) and ``Dx = d f_hat/d x`` (n, nx).
        ``params``: block params to override (``F``; C and Dx do not depend
        on it)."""
        model = self.with_params(params)
        return _output_jac(model._w(W), model._vec(x, model.nx, 'x'),
                           model._p, model._terms)

    def update_jacobian(self, W, x, r, params=None):
        """``A`` (zero), ``Bx = d dW/d x`` and ``Br = d dW/d r``, with
        ``params`` overriding ``F``."""
        model = self.with_params(params)
        return _update_jac(model._w(W), model._u(x, r), model._p,
                           model._terms)


def _freeze(value):
    if isinstance(value, np.ndarray):
        value = np.ascontiguousarray(value)
        value.flags.writeable = False
    return value


class NNEstimator(EstimatorBlock):
    """The block of Lewis's one-layer NN estimator, made by
    :func:`nn_estimator`; its :meth:`model` is the :class:`OneLayerNN` for
    some params.

    Examples
    --------
    >>> from nfblocks.blocks.nn import nn_estimator
    >>> est = nn_estimator(F=[5.0, 7.0])
    >>> type(est).__name__, est.model().F.tolist()
    ('NNEstimator', [5.0, 7.0])
    """

    def model(self, params=None):
        """The :class:`OneLayerNN` of this block with the block's terms and
        the ``F`` of ``params`` (default: the block's; unknown names
        ignored)."""
        c = self.constants
        return OneLayerNN(int(c['n']), self.param_values(params)['F'],
                          terms_from_constants(c))


def nn_estimator(n=2, F=50.0, terms=None, *, sigmoid=None, W0=None,
                 name='nn', inputs=None, outputs=None):
    r"""Lewis's one-layer NN estimator block (eqs. 2, 38), a :class:`Block`.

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
    sys : NNEstimator
        An :class:`~nfblocks.EstimatorBlock` with ``sys.x0`` and the
        analytic ``sys.jacobian(t, x, u, params=None) -> (A, B, C, D)``;
        ``sys.model(params)`` (and :func:`nn_model`) gives its
        :class:`OneLayerNN`.

    Notes
    -----
    ==========  ===================  ======================================
    kind        name                 meaning (paper eq.)
    ==========  ===================  ======================================
    input       ``x[k]``, k < 5n     regressor input, eq. (17)
    input       ``r[i]``             filtered error, eq. (14)
    output      ``fhat[i]``          ``sum_l W[l,i] phi_l(x)``, eq. (2)
    state       ``W[l,i]``           ``dW/dt = F phi r^T``, eq. (38)
    param       ``F``                adaptation gain per joint, (n,),
                                     eq. (38)
    constant    ``terms_*``          basis ``phi``, eqs. (6), (7)
    constant    ``n, L, nx``         sizes
    ==========  ===================  ======================================

    ``F`` is tunable at run time through python-control's ``params=``;
    ``fhat`` depends directly on ``x`` only (the declared feedthrough).

    Readings
    --------
    ``F`` is diagonal, one gain per joint: ``dW[l, i]/dt = F_i phi_l r_i``
    (see :class:`OneLayerNN`); zero initial weights.

    Examples
    --------
    >>> import numpy as np
    >>> from nfblocks.blocks.nn import nn_estimator, nn_model
    >>> est = nn_estimator()
    >>> est.nstates, est.ninputs, est.noutputs, est.state_labels[1]
    (20, 12, 2, 'W[0,1]')
    >>> u = np.concatenate([np.zeros(10), [1.0, 2.0]])
    >>> dW = est.dynamics(0, est.x0, u).reshape(10, 2)
    >>> dW[0].round(12)  # F phi_0(0) r^T, phi_0(0) = 0.6/2 - 0.4 = -0.1
    array([ -5., -10.])
    >>> est.dynamics(0, est.x0, u, params={'F': [10, 20]})[:2].round(12)
    array([-1., -4.])
    >>> nn_model(est, {'F': 5.0}).F.tolist()
    [5.0, 5.0]
    """
    model = OneLayerNN(n, F, terms, sigmoid=sigmoid)
    in_names, out_names, x0 = _estimator_ports(model, name, inputs, outputs,
                                               W0)
    n, nx = model.n, model.nx
    doc = {'summary': "Lewis's one-layer NN estimator of the robot "
                      "function: fhat = W^T phi(x), dW/dt = F phi r^T",
           'equations': 'output (2); update (38); regressor (17); '
                        'sigmoid (6), (7)'}
    return NNEstimator(nn_update, nn_output, inputs=in_names,
                       outputs=out_names, states=model.state_names,
                       params=model._specs, constants=model._constants,
                       x0=x0, feedthrough=np.hstack([np.ones((n, nx), bool),
                                                     np.zeros((n, n), bool)]),
                       jacobian=_nn_jacobian, name=name, doc=doc)


def nn_model(block, params=None):
    """The :class:`OneLayerNN` of an :func:`nn_estimator` block for some
    params (default: the block's; unknown names ignored): its
    :meth:`NNEstimator.model`.

    Raises
    ------
    TypeError
        If ``block`` is not an :class:`NNEstimator`.

    Examples
    --------
    >>> from nfblocks.blocks.nn import nn_estimator, nn_model
    >>> model = nn_model(nn_estimator(F=[5.0, 7.0]))
    >>> model.F.tolist(), model.terms.sigmoid
    ([5.0, 7.0], (0.6, 0.5, 0.4))
    """
    if not isinstance(block, NNEstimator):
        raise TypeError(f"nn_model needs a block made by nn_estimator, got "
                        f"{block!r}")
    return block.model(params)
