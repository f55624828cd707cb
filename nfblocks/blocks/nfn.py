"""The neuro-fuzzy network (NFN) estimator of the robot function f(x).

Implements eq. (19) ``f_hat = Xf Wf sf(x)``, its ideal adaptation law
(eqs. 24, 28), the weight hopping of eq. (31) with the direction-aware
switch of Remark 2, and the alternative weight modifications the paper names
(sigma, switching sigma, e-modification, dead zone; its reference [29],
Ioannou & Fidan, *Adaptive Control Tutorial*, SIAM 2006).

The law is written once, as loop-style kernels over plain arrays
(:func:`nfn_output`, eq. 19, and one update law for eq. 24 and every
modification, selected by the integer constant ``mod``), which run in
Python and, compiled by numba, in the fast backends.  Two layers use them:

* :func:`nfn_estimator` -- the block, an :class:`NFNEstimator`: inputs
  ``x[k]``, ``r[i]``, outputs ``fhat[i]``, states ``W[i,l,k]``; run-time
  params ``Df``, ``Xf`` and the scale/gain of the chosen modification.
* :class:`NFN` -- the immutable model: functions of ``(W, x, r)`` (output,
  update law -- both calling the kernels --, their analytic Jacobians,
  projections, the weight part of the Lyapunov function).
  :meth:`NFNEstimator.model` (and :func:`nfn_model`) gives a block's model
  for a params dict.

Indices are 0-based: joint ``i`` in ``0..n-1``, term ``l`` in ``0..L-1``,
output partition ``k`` in ``0..m-1``.

The kernels and their Jacobians are in ``_nfn_kernels``, the model in
``_nfn_model``; every name of ``__all__`` is importable from here.
"""

import numpy as np

from ._nfn_kernels import (MODIFICATIONS, _nfn_jacobian, deadzone_gain,
                           hop_switch, nfn_output, nfn_update,
                           switching_sigma)
from ._nfn_model import NFN, CentresConvert, _MOD_PARAMS
from .kinds import EstimatorBlock
from .regressors import _estimator_ports, terms_from_constants

__all__ = ['NFN', 'NFNEstimator', 'nfn_estimator', 'nfn_model',
           'MODIFICATIONS', 'CentresConvert', 'nfn_output', 'nfn_update',
           'hop_switch', 'switching_sigma', 'deadzone_gain']


class NFNEstimator(EstimatorBlock):
    """The block of the neuro-fuzzy estimator, made by
    :func:`nfn_estimator`; its :meth:`model` is the :class:`NFN` for some
    params.

    Examples
    --------
    >>> from nfblocks.blocks.nfn import nfn_estimator
    >>> est = nfn_estimator([[-1.0, 2.0]], 1.0, modification=None)
    >>> type(est).__name__, est.model({'Df': 3.0}).Df.tolist()
    ('NFNEstimator', [3.0])
    """

    def model(self, params=None):
        """The :class:`NFN` of this block for some params.

        Parameters
        ----------
        params : dict, optional
            Run-time params (as given to ``params=`` of a simulation;
            unknown names are ignored); default: the block's defaults.

        Returns
        -------
        NFN
            With the block's terms, modification and the params' ``Df``,
            ``Xf``, ``bound``, ... (for analysis: ``projections``,
            ``weights``, ``terms``, ``weight_lyapunov``, ...).
        """
        vals = self.param_values(params)
        c = self.constants
        mod = MODIFICATIONS[int(c['mod'])]
        kw = {k: vals[k] for k in _MOD_PARAMS[mod]}
        return NFN(vals['Xf'], vals['Df'], terms_from_constants(c),
                   modification=mod, **kw)


def nfn_estimator(centres, Df, terms=None, *, sigmoid=None,
                  modification='hopping', bound=None, kappa=1.0, sigma=0.1,
                  threshold=None, nu=0.1, r0=None, W0=None, name='nfn',
                  inputs=None, outputs=None):
    r"""Neuro-fuzzy estimator block (eqs. 19, 24, 31) as a :class:`Block`.

    ``f_hat_i = sum_l (Xf_i . W_il) s_l(x)`` with the weights ``W`` as
    states, adapted by the ideal law (24) or one of its modifications.
    The law is written once, in the block's kernels; ``sys.model(params)``
    (and :func:`nfn_model`) gives the matching :class:`NFN` for any
    params.

    Parameters
    ----------
    centres, Df, terms, sigmoid, modification, bound, kappa, sigma
        As in :class:`NFN` (see its Notes and Readings).
    threshold, nu, r0
        As in :class:`NFN` (see its Notes and Readings).  Note that the
        default ``modification='hopping'`` requires `bound`; pass
        ``modification=None`` for the ideal law of Theorem 1.
    W0 : array_like, shape (n, L, m) or (n*L*m,), optional
        Initial weights; default zeros (the paper gives none).  Available
        as ``sys.x0`` (flat, state order) for building ``X0``.
    name : str, optional
        System name, default ``'nfn'``.
    inputs, outputs : list of str, optional
        Override the port names (same count and order as below).

    Returns
    -------
    sys : NFNEstimator
        An :class:`~nfblocks.EstimatorBlock` with ``sys.x0`` (flat initial
        state) and the analytic ``sys.jacobian(t, x, u, params=None) -> (A,
        B, C, D)``.

    Notes
    -----
    ==========  ====================  =====================================
    kind        name                  meaning (paper eq.)
    ==========  ====================  =====================================
    input       ``x[k]``, k < 5n      regressor input, eq. (17):
                                      ``[z1, z2, sin q, cos q, dq]``
    input       ``r[i]``              filtered error, eq. (14)
    output      ``fhat[i]``           ``sum_l (Xf_i . W_il) s_l(x)``,
                                      eq. (19)
    state       ``W[i,l,k]``          ``W_f,il`` entry k, C order of
                                      ``(n, L, m)``; ``dW/dt`` eq. (24) /
                                      (31) / modification
    param       ``Df``                ``d_fi``, (n,), eqs. (24), (25)
    param       ``Xf``                centres ``Xf_i``, (n, m), eq. (19)
    param       ``bound``, ``kappa``  ``M_fi`` (n,), ``kappa``, eq. (31);
                                      hopping only
    param       ``sigma``             sigma / switching sigma only [29]
    param       ``threshold``         ``M_0`` (n,), switching sigma only
    param       ``nu``                e-modification only [29]
    param       ``r0``                dead zone only [29]
    constant    ``terms_*``           the terms ``sf``, eqs. (5)-(8)
                                      (``regressors.terms_constants``)
    constant    ``mod``               modification code 0..5 (order of
                                      :data:`MODIFICATIONS`)
    constant    ``n, L, m, nx``       sizes
    ==========  ====================  =====================================

    The params are run-time tunable through python-control's ``params=``
    (one dict for a whole loop, so their names are the NFN's own: the NN
    estimator's gain is ``F``).  A param of another modification is not
    declared, so it is ignored like any unknown name.

    ``fhat`` depends directly on ``x`` (through ``s(x)``), not on ``r``
    (the declared ``feedthrough``).  ``sys.jacobian(t, x, u, params)``
    returns the analytic Jacobians of the update and output functions
    with respect to state and input (``A: N x N, B: N x 6n, C: n x N, D:
    n x 6n``, ``N = n L m``) at those params.  Where the law switches
    (hopping, switching sigma, dead zone) it is the Jacobian of the branch
    active at ``(x, u)``.

    Readings
    --------
    Choices where the paper leaves room (details in :class:`NFN`):
    ``d_fi`` scalar per joint; ``||r||`` is the 2-norm of the whole ``r``;
    the hop is a rate term of the vector field, switched on for
    ``|p_il| >= M_fi`` with a strictly outward plain update, and is read as
    ``kappa d_fi ||r|| p_il Xf_i^T / (Xf_i Xf_i^T)``; sigma-modification
    ``-sigma d_fi W_il``; continuous switching sigma of [29] on
    ``||W_il||`` with ``sigma_0 = sigma`` and a per-joint threshold;
    e-modification ``-nu d_fi ||r|| W_il``; continuous radial dead zone on
    ``||r||``; Jacobians of the active branch, ``d||r||/dr = 0`` at
    ``r = 0``; zero initial weights.  `bound`, `threshold` and `r0` have
    no defaults (the paper gives no values; they set the problem's scale).

    The hopping switch is discontinuous: once a block reaches its bound
    while the plain law keeps pushing outward, the solution slides along
    ``|p_il| = M_fi`` (its Filippov solution freezes ``W_il``, since every
    update of ``W_il`` is parallel to ``Xf_i``) and an adaptive solver
    chatters there; tight tolerances make such runs very slow.

    Examples
    --------
    >>> import numpy as np
    >>> from nfblocks.blocks.nfn import nfn_estimator, nfn_model
    >>> Xf = [[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]]
    >>> est = nfn_estimator(Xf, [1.8, 1.5], bound=50.0, kappa=200.0)
    >>> est.nstates, est.ninputs, est.noutputs
    (100, 12, 2)
    >>> est.input_labels[10], est.output_labels
    ('r[0]', ['fhat[0]', 'fhat[1]'])
    >>> sorted(est.param_specs)
    ['Df', 'Xf', 'bound', 'kappa']
    >>> u = np.concatenate([np.ones(10), [0.1, -0.2]])
    >>> est.output(0, est.x0, u)          # zero weights: zero estimate
    array([0., 0.])
    >>> dW = est.dynamics(0, est.x0, u, params={'Df': [3.6, 3.0]})
    >>> bool(np.allclose(dW, 2 * est.dynamics(0, est.x0, u)))
    True
    >>> A, B, C, D = est.jacobian(0, est.x0, u)
    >>> A.shape, B.shape, C.shape, D.shape
    ((100, 100), (100, 12), (2, 100), (2, 12))
    >>> nfn_model(est, {'kappa': 300.0}).kappa
    300.0
    """
    model = NFN(centres, Df, terms, sigmoid=sigmoid,
                modification=modification, bound=bound, kappa=kappa,
                sigma=sigma, threshold=threshold, nu=nu, r0=r0)
    in_names, out_names, x0 = _estimator_ports(model, name, inputs, outputs,
                                               W0)
    n, nx = model.n, model.nx
    mod = model.modification
    eqs = {None: '(24)', 'hopping': '(31) with the switch of Remark 2',
           'sigma': 'sigma-modification [29]',
           'switching-sigma': 'switching sigma [29]',
           'e': 'e-modification [29]', 'deadzone': 'dead zone [29]'}[mod]
    doc = {'summary': 'Neuro-fuzzy estimator of the robot function: '
                      'fhat_i = sum_l (Xf_i . W_il) s_l(x), weights '
                      f'adapted by {"the ideal law" if mod is None else mod}',
           'equations': f'output (19); ideal law (24) (= (28)); update {eqs};'
                        ' regressor (17); terms (5)-(8); Lyapunov (25)'}
    return NFNEstimator(model._update, nfn_output, inputs=in_names,
                        outputs=out_names, states=model.state_names,
                        params=model._specs, constants=model._constants,
                        x0=x0, feedthrough=np.hstack([
                            np.ones((n, nx), bool), np.zeros((n, n), bool)]),
                        jacobian=_nfn_jacobian, name=name, doc=doc)


def nfn_model(block, params=None):
    """The :class:`NFN` of an :func:`nfn_estimator` block for some params:
    its :meth:`NFNEstimator.model`.

    Parameters
    ----------
    block : NFNEstimator
        Made by :func:`nfn_estimator`.
    params : dict, optional
        Run-time params (as given to ``params=`` of a simulation; unknown
        names are ignored); default: the block's defaults.

    Returns
    -------
    NFN

    Raises
    ------
    TypeError
        If ``block`` is not an :class:`NFNEstimator`.

    Examples
    --------
    >>> from nfblocks.blocks.nfn import nfn_estimator, nfn_model
    >>> est = nfn_estimator([[-1.0, 2.0]], 1.0, modification=None)
    >>> nfn_model(est, {'Df': 3.0, 'Xf': [[1.0, 4.0]]}).centres.tolist()
    [[1.0, 4.0]]
    """
    if not isinstance(block, NFNEstimator):
        raise TypeError(f"nfn_model needs a block made by nfn_estimator, got "
                        f"{block!r}")
    return block.model(params)
