"""Block kinds: what a block is, as a type, and the model it answers with.

A kind is an abstract subclass of :class:`~nfblocks.Block` that says what
its blocks are and declares the method through which the analysis tools
read the model behind one:

==================================  =====================================
kind                                its blocks answer
==================================  =====================================
:class:`ArmPlantBlock`              ``model_at(t, params=None)``: the
                                    :class:`~nfblocks.Manipulator` the
                                    plant follows at time ``t``
:class:`EstimatorBlock`             ``model(params=None)``: the model
                                    of the estimate and its update law (an
                                    :class:`~nfblocks.NFN` or a
                                    :class:`~nfblocks.OneLayerNN`)
:class:`ModelBasedControllerBlock`  ``model(params=None)``: the nominal
                                    :class:`~nfblocks.Manipulator` the
                                    control law is computed from
==================================  =====================================

The bundled factories return blocks of these kinds:
:func:`~nfblocks.arm_plant` an :class:`ArmPlantBlock`,
:func:`~nfblocks.nfn_estimator` and :func:`~nfblocks.nn_estimator` an
:class:`EstimatorBlock`, :func:`~nfblocks.ctpd_controller` a
:class:`ModelBasedControllerBlock`.  A block you write is of a kind when
its class derives from the kind and defines the method; the functions
that read the model of a block (``plant_model`` of
:mod:`nfblocks.blocks.plant`, ``estimator_model`` of
:mod:`nfblocks.blocks.estimators`, ``ctpd_model`` of
:mod:`nfblocks.blocks.ctpd`) and the tools built on them
(:func:`~nfblocks.lyapunov_monitor`,
:func:`~nfblocks.fit_reference_weights`,
:func:`~nfblocks.plotting.plot_weight_norms`) then take it, and refuse a
block of no kind with a TypeError.

A kind declares nothing else: its blocks are made by the constructor of
:class:`~nfblocks.Block` and are Blocks in every other respect (kernels,
params, Jacobian, events, the compiled backends); copies and pickles keep
their class.  The methods are abstract: a class of a kind that does not
define its method cannot be instantiated.

Examples
--------
>>> import nfblocks as nfb
>>> arm = nfb.TwoLinkArm()
>>> isinstance(nfb.arm_plant(arm), nfb.ArmPlantBlock)
True
>>> isinstance(nfb.nn_estimator(), nfb.EstimatorBlock)
True
>>> isinstance(nfb.ctpd_controller(arm), nfb.ModelBasedControllerBlock)
True
>>> isinstance(nfb.torque_sum(), (nfb.ArmPlantBlock, nfb.EstimatorBlock))
False
"""

from __future__ import annotations

import abc

from ._block import Block

__all__ = ['ArmPlantBlock', 'EstimatorBlock', 'ModelBasedControllerBlock']


class ArmPlantBlock(Block, metaclass=abc.ABCMeta):
    """A block that is a manipulator plant: states ``q[i]``, ``dq[i]``,
    inputs ``tau[i]``, ``tau_d[i]`` (eq. 11), and the arm it follows.

    A subclass defines :meth:`model_at`; it is made with the arguments of
    :class:`~nfblocks.Block`.  :func:`~nfblocks.arm_plant` returns one.

    Examples
    --------
    A one-link arm written as a block of this kind:

    >>> import math, nfblocks as nfb
    >>> def swing(t, x, u, p, dx):        # M ddq + m g l cos q = tau - tau_d
    ...     dx[0] = x[1]
    ...     dx[1] = ((u[0] - u[1] - p.m * p.g * p.l * math.cos(x[0]))
    ...              / (p.m * p.l * p.l))
    >>> class Pendulum(nfb.ArmPlantBlock):
    ...     def model_at(self, t, params=None):
    ...         p = self.p if params is None else self.param_tuple(params)
    ...         return nfb.PlanarArm([p.m], [p.l], p.g)
    >>> plant = Pendulum(swing, None, inputs=['tau[0]', 'tau_d[0]'],
    ...                  outputs=['q[0]', 'dq[0]'], states=['q[0]', 'dq[0]'],
    ...                  params={'m': 1.0, 'l': 0.5, 'g': 9.8},
    ...                  feedthrough=False, name='plant')
    >>> plant.model_at(0.0, {'m': 2.0})
    PlanarArm(masses=(2.0,), lengths=(0.5,), g=9.8, friction=None)
    >>> from nfblocks.blocks.plant import plant_model
    >>> plant_model(plant)(1.0).inertia([0.0]).tolist()
    [[0.25]]
    """

    @abc.abstractmethod
    def model_at(self, t, params=None):
        """The :class:`~nfblocks.Manipulator` the plant follows at time
        ``t`` (s).

        Parameters
        ----------
        t : float
        params : dict, optional
            Run-time params, as given to a simulation (unknown names are
            ignored, missing ones take their defaults).  None: the
            block's current params.

        Returns
        -------
        Manipulator
        """

    def model_function(self, params=None):
        """:meth:`model_at` for ``params`` as a function of time, for many
        calls (a kind whose models take work to build builds them once
        here).

        Parameters
        ----------
        params : dict, optional
            As in :meth:`model_at`.

        Returns
        -------
        callable
            ``model_at(t) -> Manipulator``.
        """
        return lambda t: self.model_at(t, params)


class EstimatorBlock(Block, metaclass=abc.ABCMeta):
    """A block that estimates the robot function: inputs ``x[k]`` (the
    regressor of eq. 17) and ``r[i]`` (the filtered error), outputs
    ``fhat[i]``, its weights as states, and the model of its estimate and
    update law.

    A subclass defines :meth:`model`; it is made with the arguments of
    :class:`~nfblocks.Block`.  :func:`~nfblocks.nfn_estimator` and
    :func:`~nfblocks.nn_estimator` return one.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> est = nfb.nn_estimator(F=[5.0, 7.0])
    >>> isinstance(est, nfb.EstimatorBlock)
    True
    >>> est.model({'F': 2.0}).F.tolist()
    [2.0, 2.0]
    """

    @abc.abstractmethod
    def model(self, params=None):
        """The model of the estimate and its update law with ``params``.

        Parameters
        ----------
        params : dict, optional
            Run-time params, as given to a simulation (unknown names are
            ignored, missing ones take their defaults).  None: the
            block's defaults.

        Returns
        -------
        NFN or OneLayerNN
            What :func:`~nfblocks.lyapunov_monitor` and
            :func:`~nfblocks.plotting.plot_weight_norms` read: an
            :class:`~nfblocks.NFN`, else a model with the attributes and
            methods of a :class:`~nfblocks.OneLayerNN`.
        """


class ModelBasedControllerBlock(Block, metaclass=abc.ABCMeta):
    """A controller computed from a nominal model of the arm: outputs
    ``tau[i]`` from the joint states and the reference, and the nominal
    model it uses.

    A subclass defines :meth:`model`; it is made with the arguments of
    :class:`~nfblocks.Block`.  :func:`~nfblocks.ctpd_controller` returns
    one.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> ctpd = nfb.ctpd_controller(nfb.TwoLinkArm())
    >>> isinstance(ctpd, nfb.ModelBasedControllerBlock)
    True
    >>> ctpd.model({'masses_hat': [1.0, 0.8]}) == nfb.TwoLinkArm(m2=0.8)
    True
    """

    @abc.abstractmethod
    def model(self, params=None):
        """The nominal model with ``params``.

        Parameters
        ----------
        params : dict, optional
            Run-time params, as given to a simulation (unknown names are
            ignored, missing ones take their defaults).  None: the
            block's current params.

        Returns
        -------
        Manipulator
        """
