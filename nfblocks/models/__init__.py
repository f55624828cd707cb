"""Arm physics: the :class:`Manipulator` protocol and the planar arm models.

Nothing here knows about blocks or simulation; the blocks of
:mod:`nfblocks.blocks` take a model as construction data.
"""

from .arm import (Manipulator, Friction, TwoLinkArm, PlanarArm,
                  ThreeLinkArm, numerical_jacobians, check_model)

__all__ = ['Manipulator', 'Friction', 'TwoLinkArm', 'PlanarArm',
           'ThreeLinkArm', 'numerical_jacobians', 'check_model']
