"""Save and load time responses: :func:`save`, :func:`load`.

A :class:`control.TimeResponseData` is written as one ``.npz`` file
(:func:`numpy.savez`), readable with numpy alone and with
``allow_pickle=False``:

============================  ================================================
array                         content
============================  ================================================
``time``                      ``resp.t``
``outputs``                   ``resp.y`` (noutputs, ntimes) or, for several
                              traces, (noutputs, ntraces, ntimes)
``states``, ``inputs``        ``resp.x``, ``resp.u`` (absent when None)
``output_labels``,            the signal names, as numpy string arrays
``state_labels``,
``input_labels``
``meta``                      one JSON string: ``format``
                              (``'nfblocks.response'``), ``version`` (1),
                              ``sysname``, ``title``, ``issiso``,
                              ``transpose``, ``squeeze``, ``return_x``,
                              ``plot_inputs``, ``multi_trace``,
                              ``trace_labels``, ``trace_types``, ``success``,
                              ``message``, ``params`` (arrays as lists) and
                              ``attributes``: the extra attributes
                              :func:`nfblocks.simulate` sets
                              (``run_info`` as a dict, ``backend``,
                              ``nfev``, ``wall_time``, ``segments``,
                              ``solver``); non-finite numbers as Python's
                              :mod:`json` writes them (``Infinity``,
                              ``NaN``)
============================  ================================================

The file is written under a temporary name in the target folder and renamed
into place, so a reader never sees half a file.

Examples
--------
>>> import os, tempfile, numpy as np, control as ct, nfblocks as nfb
>>> t = np.linspace(0, 1, 5)
>>> resp = ct.TimeResponseData(t, np.vstack([t, 2 * t]), issiso=False,
...                            output_labels=['e[0]', 'e[1]'], sysname='demo')
>>> resp.backend = 'compiled'
>>> path = os.path.join(tempfile.mkdtemp(), 'run.npz')
>>> nfb.save(resp, path)
>>> back = nfb.load(path)
>>> back.output_labels, back.sysname, back.backend
(['e[0]', 'e[1]'], 'demo', 'compiled')
>>> bool(np.array_equal(back.outputs, resp.outputs))
True
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import control as ct

from ._files import atomic_write

__all__ = ['save', 'load', 'FORMAT', 'VERSION', 'plain']

#: The ``format`` entry of the metadata.
FORMAT = 'nfblocks.response'
#: The format version written by :func:`save`.
VERSION = 1

_ATTRIBUTES = ('run_info', 'backend', 'nfev', 'wall_time', 'segments',
               'solver')


def plain(value, nonfinite=None):
    """``value`` as plain JSON data: numpy arrays and tuples become lists,
    numpy scalars Python numbers, non-finite floats ``nonfinite`` (default
    None: strict JSON; ``nonfinite='keep'`` keeps them as floats), dict keys
    str; anything else JSON cannot hold becomes its ``repr``.

    >>> plain({'a': np.array([1.5, np.inf]), 'b': (np.int64(2), None)})
    {'a': [1.5, None], 'b': [2, None]}
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isfinite(v) or nonfinite == 'keep':
            return v
        return nonfinite
    if isinstance(value, np.ndarray):
        return plain(value.tolist(), nonfinite)
    if isinstance(value, dict):
        return {str(k): plain(v, nonfinite) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, nonfinite) for v in value]
    return repr(value)


def _attribute(response, key):
    value = getattr(response, key)
    if key == 'run_info' and hasattr(value, 'as_dict'):
        return value.as_dict()
    return value


def _labels(labels):
    labels = [] if labels is None else [str(s) for s in labels]
    return np.array(labels, dtype=str) if labels else np.zeros(0, dtype='<U1')


def save(response, path, *, compress=False):
    """Write a time response to ``path`` (an ``.npz`` file).

    Parameters
    ----------
    response : control.TimeResponseData
        E.g. the result of :func:`nfblocks.simulate`.
    path : str or os.PathLike
        The file to write (replaced if it exists; the name is used as
        given, so end it with ``.npz``).
    compress : bool, optional
        Use :func:`numpy.savez_compressed` (smaller, slower).

    Notes
    -----
    The format is described in the module docstring of :mod:`nfblocks.io`.
    The data go to a temporary file in the same folder, renamed into place
    when complete.
    """
    if not isinstance(response, ct.TimeResponseData):
        raise TypeError(f"response must be a control.TimeResponseData, got "
                        f"{type(response).__name__}")
    path = os.fspath(path)
    ntraces = int(getattr(response, 'ntraces', 0) or 0)
    meta = {
        'format': FORMAT, 'version': VERSION,
        'sysname': response.sysname, 'title': response.title,
        'issiso': bool(response.issiso),
        'transpose': bool(response.transpose),
        'squeeze': response.squeeze,
        'return_x': bool(response.return_x),
        'plot_inputs': bool(getattr(response, 'plot_inputs', True)),
        'multi_trace': ntraces > 0,
        'trace_labels': plain(getattr(response, 'trace_labels', None)),
        'trace_types': plain(getattr(response, 'trace_types', None)),
        'success': bool(getattr(response, 'success', True)),
        'message': getattr(response, 'message', None),
        'params': plain(getattr(response, 'params', None), 'keep'),
        'attributes': {k: plain(_attribute(response, k), 'keep')
                       for k in _ATTRIBUTES if hasattr(response, k)},
    }
    arrays = {'time': np.asarray(response.t, dtype=float),
              'outputs': np.asarray(response.y, dtype=float),
              'output_labels': _labels(response.output_labels),
              'state_labels': _labels(response.state_labels),
              'input_labels': _labels(response.input_labels),
              'meta': np.array(json.dumps(meta))}
    if response.x is not None:
        arrays['states'] = np.asarray(response.x, dtype=float)
    if response.u is not None:
        arrays['inputs'] = np.asarray(response.u, dtype=float)
    with atomic_write(path, 'wb') as f:
        (np.savez_compressed if compress else np.savez)(f, **arrays)


def load(path):
    """Read a time response written by :func:`save`.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    control.TimeResponseData
        With the time, outputs, states, inputs, signal labels, ``sysname``,
        ``title`` and ``params`` of the saved response, and its extra
        attributes (``backend``, ``nfev``, ``wall_time``, ``segments``,
        ``solver``) where it had them.  Params saved as arrays come back
        as lists.
    """
    with np.load(os.fspath(path), allow_pickle=False) as z:
        if 'meta' not in z.files:
            raise ValueError(f"{os.fspath(path)!r} is not a response saved by "
                             f"nfblocks.save (no 'meta' entry)")
        meta = json.loads(str(z['meta']))
        if meta.get('format') != FORMAT:
            raise ValueError(f"{os.fspath(path)!r} is not a response saved by "
                             f"nfblocks.save (format {meta.get('format')!r})")
        if meta.get('version', 0) > VERSION:
            raise ValueError(f"{os.fspath(path)!r} has format version "
                             f"{meta['version']}; this nfblocks reads up to "
                             f"{VERSION}")
        data = {k: z[k] for k in z.files if k != 'meta'}
    labels = {k: data[k].tolist() or None
              for k in ('output_labels', 'state_labels', 'input_labels')}
    resp = ct.TimeResponseData(
        data['time'], data['outputs'], data.get('states'),
        data.get('inputs'), issiso=meta['issiso'],
        output_labels=labels['output_labels'],
        state_labels=labels['state_labels'],
        input_labels=labels['input_labels'], title=meta['title'],
        transpose=meta['transpose'], return_x=meta['return_x'],
        squeeze=meta['squeeze'], multi_trace=meta['multi_trace'],
        trace_labels=meta['trace_labels'], trace_types=meta['trace_types'],
        plot_inputs=meta['plot_inputs'], sysname=meta['sysname'],
        params=meta['params'], success=meta['success'],
        message=meta['message'])
    for key, value in meta.get('attributes', {}).items():
        if key == 'segments' and value is not None:
            value = [tuple(s) for s in value]
        if key == 'run_info' and isinstance(value, dict):
            from .engine.limits import RunInfo
            value = RunInfo(**value)
        setattr(resp, key, value)
    return resp
