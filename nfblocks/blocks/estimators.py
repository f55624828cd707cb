"""The model behind an estimator block, for analysis tools."""

from __future__ import annotations

from .kinds import EstimatorBlock

__all__ = ['estimator_model']


def estimator_model(block, params=None):
    """The model of an estimator block with ``params`` applied: the
    :class:`~nfblocks.NFN` or :class:`~nfblocks.OneLayerNN` of a block made
    by :func:`~nfblocks.nfn_estimator` or :func:`~nfblocks.nn_estimator`,
    or what a user's :class:`~nfblocks.EstimatorBlock` answers (its
    :meth:`~nfblocks.EstimatorBlock.model`).

    Raises
    ------
    TypeError
        If ``block`` is not an :class:`~nfblocks.EstimatorBlock`.

    Examples
    --------
    >>> import nfblocks as nfb
    >>> from nfblocks.blocks.estimators import estimator_model
    >>> estimator_model(nfb.nn_estimator(), {'F': 3.0}).F.tolist()
    [3.0, 3.0]
    """
    if not isinstance(block, EstimatorBlock):
        raise TypeError(f"block {getattr(block, 'name', block)!r} is not an "
                        f"estimator block (an EstimatorBlock, such as "
                        f"nfn_estimator's or nn_estimator's)")
    return block.model(params)
