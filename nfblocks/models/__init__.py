"""Arm physics: the :class:`Manipulator` protocol, the planar arm models and
:class:`SerialArm` (URDF robots, via Pinocchio).

Nothing here knows about blocks or simulation; the blocks of
:mod:`nfblocks.blocks` take a model as construction data.
"""

from .arm import (Manipulator, Friction, TwoLinkArm, PlanarArm,
                  ThreeLinkArm, numerical_jacobians, check_model)
from .serial import SerialArm

__all__ = ['Manipulator', 'Friction', 'TwoLinkArm', 'PlanarArm',
           'ThreeLinkArm', 'numerical_jacobians', 'check_model', 'SerialArm']
