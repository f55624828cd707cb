"""The model behind an estimator block, for analysis tools."""

from __future__ import annotations

__all__ = ['estimator_model']


def estimator_model(block, params=None):
    """The :class:`~nfblocks.NFN` or :class:`~nfblocks.OneLayerNN` of an
    estimator block made by :func:`~nfblocks.nfn_estimator` or
    :func:`~nfblocks.nn_estimator`, with ``params`` applied.

    Raises
    ------
    TypeError
        If ``block`` is not such a block.
    """
    from .nfn import nfn_model
    from .nn import nn_model
    for make in (nfn_model, nn_model):
        try:
            return make(block, params)
        except TypeError:
            continue
    raise TypeError(f"block {getattr(block, 'name', block)!r} is not an NFN "
                    f"or NN estimator block")
