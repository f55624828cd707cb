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
import zipfile
import zlib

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


#: The entries :func:`save` always writes, and what each must hold.
_ENTRIES = {'meta': 'text', 'time': 'numbers', 'outputs': 'numbers',
            'output_labels': 'text', 'state_labels': 'text',
            'input_labels': 'text'}
_OPTIONAL = {'states': 'numbers', 'inputs': 'numbers'}
#: The metadata keys :func:`load` needs, and the JSON types each may have
#: (None: any).
_META = {'issiso': (bool,), 'transpose': (bool,), 'return_x': (bool,),
         'squeeze': (bool, type(None)), 'multi_trace': (bool,),
         'plot_inputs': (bool,), 'success': (bool,),
         'sysname': (str, type(None)), 'title': (str, type(None)),
         'message': (str, type(None)), 'trace_labels': (list, type(None)),
         'trace_types': (list, type(None)), 'params': None}
_JSON_TYPES = {bool: 'true/false', type(None): 'null', str: 'a string',
               list: 'a list'}


class _Bad(Exception):
    """What is wrong with the file (turned into the ValueError of
    :func:`load`, which adds the file's name)."""


def _open_npz(f):
    """``f`` (a binary file at its start) as an ``NpzFile``; ``_Bad`` if it
    is not a zip archive."""
    head = f.read(8)
    f.seek(0)
    if not head:
        raise _Bad("the file is empty (0 bytes), not an .npz file")
    if head.startswith(b'\x93NUMPY'):
        raise _Bad("it holds a single numpy array (.npy), not an .npz file")
    if not head.startswith((b'PK\x03\x04', b'PK\x05\x06')):
        raise _Bad(f"it is not an .npz file (not a zip archive; it starts "
                   f"with {head!r})")
    try:
        z = np.load(f, allow_pickle=False)
    except (zipfile.BadZipFile, EOFError, ValueError, OSError, zlib.error,
            NotImplementedError, RuntimeError) as exc:
        raise _Bad(f"it is not a complete .npz file: the zip archive is "
                   f"truncated or damaged ({exc})") from None
    return z


def _entry(z, key, kind):
    """Entry ``key`` of ``z`` as an array of ``kind`` (``'numbers'`` or
    ``'text'``); ``_Bad`` if it is damaged or holds something else."""
    try:
        a = z[key]
    except ValueError as exc:
        if 'pickle' in str(exc).lower():
            raise _Bad(f"entry {key!r} holds pickled Python objects (an "
                       f"object array), which nfblocks.load does not "
                       f"unpickle") from None
        raise _Bad(f"entry {key!r} is truncated or damaged ({exc})") \
            from None
    except (zipfile.BadZipFile, EOFError, OSError, zlib.error, KeyError,
            NotImplementedError, RuntimeError) as exc:
        # NotImplementedError, RuntimeError: a damaged header reads as an
        # unknown compression method or an encrypted member
        raise _Bad(f"entry {key!r} is truncated or damaged "
                   f"({type(exc).__name__}: {exc})") from None
    if kind == 'numbers' and a.dtype.kind not in 'iuf':
        raise _Bad(f"entry {key!r} holds {a.dtype} data, not real numbers")
    if kind == 'text' and (a.dtype.kind != 'U' or (
            a.ndim != (0 if key == 'meta' else 1))):
        want = 'one string' if key == 'meta' else 'a list of strings'
        raise _Bad(f"entry {key!r} must hold {want}, got {a.dtype} data of "
                   f"shape {a.shape}")
    return a


def _metadata(text):
    """The metadata dict of the JSON ``text``; ``_Bad`` if it is not JSON,
    not a response's metadata, or misses a key."""
    try:
        meta = json.loads(text)
    except (ValueError, RecursionError) as exc:   # JSONDecodeError, nesting
        raise _Bad(f"its metadata (entry 'meta') is not valid JSON "
                   f"({exc})") from None
    if not isinstance(meta, dict):
        raise _Bad(f"its metadata (entry 'meta') must be a JSON object, "
                   f"got {type(meta).__name__}")
    if meta.get('format') != FORMAT:
        raise _Bad(f"it is not a response saved by nfblocks.save "
                   f"(metadata format {meta.get('format')!r}, not "
                   f"{FORMAT!r}): it was written by something else")
    version = meta.get('version', 0)
    if isinstance(version, bool) or not isinstance(version, int):
        raise _Bad(f"its metadata has format version {version!r}, not an "
                   f"integer")
    if version > VERSION:
        raise _Bad(f"it has format version {version}; this nfblocks reads "
                   f"up to {VERSION}")
    missing = [k for k in _META if k not in meta]
    if missing:
        raise _Bad(f"its metadata misses the key"
                   f"{'s' if len(missing) > 1 else ''} "
                   f"{', '.join(map(repr, missing))}")
    for key, types in _META.items():
        if types is not None and not isinstance(meta[key], types):
            want = ' or '.join(_JSON_TYPES[t] for t in types)
            raise _Bad(f"its metadata {key!r} must be {want}, got "
                       f"{meta[key]!r}")
    for key in ('trace_labels', 'trace_types'):
        if meta[key] is not None and not all(isinstance(s, str)
                                             for s in meta[key]):
            raise _Bad(f"its metadata {key!r} must be a list of strings, "
                       f"got {meta[key]!r}")
    attributes = meta.get('attributes', {})
    if not isinstance(attributes, dict):
        raise _Bad(f"its metadata 'attributes' must be a JSON object, got "
                   f"{attributes!r}")
    unknown = sorted(set(attributes) - set(_ATTRIBUTES))
    if unknown:
        raise _Bad(f"its metadata 'attributes' has unknown entries "
                   f"{unknown} (known: {list(_ATTRIBUTES)})")
    return meta


def _attributes(attributes):
    """The saved extra attributes as :func:`nfblocks.simulate` sets them;
    ``_Bad`` for values of the wrong kind."""
    out = {}
    for key, value in attributes.items():
        try:
            if key == 'segments' and value is not None:
                value = [tuple(s) for s in value]
            if key == 'run_info' and isinstance(value, dict):
                from .engine.limits import RunInfo
                value = RunInfo(**value)
        except TypeError as exc:
            raise _Bad(f"its metadata attribute {key!r} is not what "
                       f"nfblocks.save writes ({exc})") from None
        out[key] = value
    return out


def _response(data, meta):
    """The ``TimeResponseData`` of the arrays ``data`` and metadata
    ``meta``; ``_Bad`` if their sizes do not fit together."""
    shapes = ', '.join(f"{k} {data[k].shape}" for k in
                       ('time', 'outputs', 'states', 'inputs') if k in data)
    try:
        resp = ct.TimeResponseData(
            data['time'], data['outputs'], data.get('states'),
            data.get('inputs'), issiso=meta['issiso'], title=meta['title'],
            transpose=meta['transpose'], return_x=meta['return_x'],
            squeeze=meta['squeeze'], multi_trace=meta['multi_trace'],
            trace_labels=meta['trace_labels'],
            trace_types=meta['trace_types'],
            plot_inputs=meta['plot_inputs'], sysname=meta['sysname'],
            params=meta['params'], success=meta['success'],
            message=meta['message'])
    except (ValueError, TypeError, IndexError) as exc:
        raise _Bad(f"its arrays have inconsistent sizes ({shapes}): "
                   f"{exc}") from None
    for signal, count in (('output', resp.noutputs), ('state', resp.nstates),
                          ('input', resp.ninputs)):
        key = f'{signal}_labels'
        labels = data[key].tolist() or None
        if labels is not None and len(labels) != count:
            raise _Bad(f"it has inconsistent sizes: {len(labels)} {signal} "
                       f"labels (entry {key!r}) for {count} {signal}"
                       f"{'' if count == 1 else 's'} ({shapes})")
        setattr(resp, key, labels)
    return resp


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

    Raises
    ------
    OSError
        The file cannot be opened (it does not exist, is a folder, or may
        not be read).
    ValueError
        The file is not a response saved by :func:`save`: it is empty, not
        an ``.npz`` (zip) file, truncated or damaged, misses an entry of
        the format, holds pickled Python objects (never unpickled), its
        metadata is not valid JSON, misses a key or was written by
        something else, or its arrays and signal labels have inconsistent
        sizes.  The message names the file and says what is wrong with it.
    """
    path = os.fspath(path)
    with open(path, 'rb') as f:
        try:
            with _open_npz(f) as z:
                names = set(z.files)
                if 'meta' not in names:
                    listed = ', '.join(map(repr, sorted(names))) or 'none'
                    raise _Bad(f"it is not a response saved by "
                               f"nfblocks.save (no 'meta' entry; its "
                               f"entries: {listed})")
                meta = _metadata(str(_entry(z, 'meta', 'text')))
                missing = [k for k in _ENTRIES if k not in names]
                if missing:
                    raise _Bad(f"it misses the entr"
                               f"{'ies' if len(missing) > 1 else 'y'} "
                               f"{', '.join(map(repr, missing))} of a "
                               f"saved response (truncated, or written by "
                               f"something else)")
                data = {k: _entry(z, k, kind) for k, kind in
                        list(_ENTRIES.items()) + list(_OPTIONAL.items())
                        if k in names and k != 'meta'}
            attributes = _attributes(meta.get('attributes', {}))
            resp = _response(data, meta)
        except _Bad as exc:
            raise ValueError(f"cannot load {path!r}: {exc}") from None
    for key, value in attributes.items():
        setattr(resp, key, value)
    return resp
