"""Writing output files safely: :func:`atomic_write`, :func:`atomic_path`,
:func:`savefig` and :func:`check_output_folder`.

Every file the ``nfblocks`` commands write goes to a temporary name in the
folder of its target (``.<name>.<random>.tmp``; :func:`atomic_path`, for
writers that open the file themselves, adds the target's extension) and is
renamed over the target (:func:`os.replace`) only once it is complete.  A
reader, or a run stopped at any moment (Ctrl-C, an exception, a full
disk), therefore sees either the old version of a file or the new one,
never half a file; the temporary file is removed on any exception,
``KeyboardInterrupt`` included.  This protects against the process stopping, not against a power
cut (the data are not synced to disk).

Examples
--------
>>> import os, tempfile
>>> folder = tempfile.mkdtemp()
>>> path = os.path.join(folder, 'notes.txt')
>>> with atomic_write(path) as f:
...     _ = f.write('first version\\n')
>>> try:
...     with atomic_write(path) as f:
...         _ = f.write('second ver')
...         raise RuntimeError('stopped halfway')
... except RuntimeError:
...     pass
>>> open(path).read()                 # the old version, whole
'first version\\n'
>>> os.listdir(folder)                # no temporary file left behind
['notes.txt']
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import stat

from ._sigint import sigint_held

__all__ = ['atomic_write', 'atomic_path', 'savefig', 'check_output_folder',
           'OutputFolderError']

_FLAGS = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, 'O_BINARY', 0)
          | getattr(os, 'O_NOFOLLOW', 0) | getattr(os, 'O_CLOEXEC', 0))


@contextlib.contextmanager
def _interrupts_deferred():
    """Hold back Ctrl-C (SIGINT) for the duration of a few system calls
    (creating, renaming or removing a temporary file), and raise the
    ``KeyboardInterrupt`` after them (see :func:`~nfblocks._sigint.
    sigint_held`)."""
    hits = []
    try:
        with sigint_held() as hits:
            yield
    finally:
        if hits:
            raise KeyboardInterrupt


#: The names :func:`_create_temp` gives (``suffix``: a file extension).
_LEFTOVER = re.compile(r'\A\..+\.[0-9a-f]{8}\.tmp(\.[A-Za-z0-9]{1,8})?\Z',
                       re.S)


def _create_temp(folder, name, suffix=''):
    """Create a new empty file ``<folder>/.<name>.<random>.tmp<suffix>``
    (mode 0666 less the umask, as :func:`open` would) and return ``(fd,
    path)``."""
    base = '.' + name[:200] + '.'
    for _ in range(100):
        tmp = os.path.join(folder, base + secrets.token_hex(4) + '.tmp'
                           + suffix)
        try:
            return os.open(tmp, _FLAGS, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name for {name!r} in "
                          f"{folder!r}")        # pragma: no cover


@contextlib.contextmanager
def atomic_write(path, mode='w', *, encoding=None, newline=None):
    """Open a temporary file next to ``path`` for writing; rename it to
    ``path`` when the ``with`` block ends normally, remove it if the block
    raises (``KeyboardInterrupt`` included).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.  An existing file is replaced (keeping its
        permission bits) only once the new content is complete.
    mode : {'w', 'wt', 'wb'}, optional
        Text (default) or binary.
    encoding : str, optional
        Text mode only; default ``'utf-8'``.
    newline : str, optional
        Text mode only, as for :func:`open`.

    Yields
    ------
    file object
        The open temporary file.

    Examples
    --------
    >>> import os, tempfile, json
    >>> path = os.path.join(tempfile.mkdtemp(), 'data.json')
    >>> with atomic_write(path) as f:
    ...     json.dump({'a': 1}, f)
    >>> with open(path) as f:
    ...     json.load(f)
    {'a': 1}
    >>> with atomic_write(path, 'wb') as f:
    ...     _ = f.write(b'\\x89PNG')
    >>> open(path, 'rb').read()
    b'\\x89PNG'
    """
    if mode not in ('w', 'wt', 'wb'):
        raise ValueError(f"mode must be 'w', 'wt' or 'wb', got {mode!r}")
    binary = mode == 'wb'
    if binary and (encoding is not None or newline is not None):
        raise ValueError("encoding and newline apply to text mode only")
    path, folder = _target(path)
    fd = tmp = f = None
    try:
        with _interrupts_deferred():
            fd, tmp = _create_temp(folder, os.path.basename(path))
            f = os.fdopen(fd, mode) if binary else os.fdopen(
                fd, mode, encoding=encoding or 'utf-8', newline=newline)
        yield f
        with _interrupts_deferred():
            f.close()
            _replace(tmp, path)
            tmp = None
    except BaseException:
        with _interrupts_deferred():
            try:
                if f is not None:
                    f.close()
                elif fd is not None:
                    os.close(fd)
            except OSError:
                pass
            _remove(tmp)
        raise


def _target(path):
    """``path`` as a str, where a symbolic link points (as :func:`open`
    would write), and its folder."""
    path = os.fspath(path)
    if os.path.islink(path):
        path = os.path.realpath(path)
    return path, os.path.dirname(os.path.abspath(path))


def _replace(tmp, path):
    """Rename the complete ``tmp`` over ``path``, keeping the permission
    bits of an existing ``path``."""
    try:
        os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
    except OSError:                     # no old file (or not ours to copy)
        pass
    os.replace(tmp, path)


def _remove(tmp):
    """Remove the temporary file ``tmp`` (None: nothing), if it is there."""
    if tmp is not None:
        try:
            os.unlink(tmp)
        except OSError:
            pass


@contextlib.contextmanager
def atomic_path(path):
    """A temporary file name next to ``path``, for writers that open the
    file by name themselves (an external program, a movie writer): the
    file is renamed to ``path`` when the ``with`` block ends normally and
    removed if the block raises (``KeyboardInterrupt`` included).

    The temporary name is ``.<name>.<random>.tmp<ext>``, ending with the
    extension of ``path``, so a writer that picks its format from the
    name (Pillow, ffmpeg) picks that of ``path``.  The file exists (empty)
    when the block starts; the writer replaces its content.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.  An existing file is replaced (keeping its
        permission bits) only once the new content is complete.

    Yields
    ------
    str
        The temporary file's path.

    Examples
    --------
    >>> import os, tempfile
    >>> from PIL import Image
    >>> folder = tempfile.mkdtemp()
    >>> path = os.path.join(folder, 'dot.gif')
    >>> with atomic_path(path) as tmp:
    ...     tmp.endswith('.tmp.gif'), os.path.dirname(tmp) == folder
    ...     Image.new('L', (2, 2)).save(tmp)       # format from the name
    (True, True)
    >>> Image.open(path).format, os.listdir(folder)
    ('GIF', ['dot.gif'])
    """
    path, folder = _target(path)
    tmp = None
    try:
        with _interrupts_deferred():
            fd, tmp = _create_temp(folder, os.path.basename(path),
                                   os.path.splitext(path)[1])
            os.close(fd)
        yield tmp
        with _interrupts_deferred():
            _replace(tmp, path)
            tmp = None
    except BaseException:
        with _interrupts_deferred():
            _remove(tmp)
        raise


def savefig(fig, path, **kwargs):
    """``fig.savefig`` to a temporary file renamed to ``path`` when
    complete (see :func:`atomic_write`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike
        The file, named exactly so (no extension is added).
    **kwargs
        Passed to :meth:`matplotlib.figure.Figure.savefig`.  Without
        ``format``, the format is the extension of ``path`` (``.png``,
        ``.svg``, ``.pdf``, ...), else matplotlib's ``savefig.format``.

    Returns
    -------
    str
        ``path``.

    Examples
    --------
    >>> import os, tempfile
    >>> from matplotlib.figure import Figure
    >>> fig = Figure()
    >>> _ = fig.subplots().plot([0, 1], [1, 0])
    >>> path = savefig(fig, os.path.join(tempfile.mkdtemp(), 'line.svg'))
    >>> open(path).read(200).count('<svg')
    1
    """
    path = os.fspath(path)
    fmt = kwargs.pop('format', None)
    if fmt is None:
        fmt = os.path.splitext(path)[1][1:].lower()
        if not fmt:
            import matplotlib
            fmt = matplotlib.rcParams['savefig.format']
    with atomic_write(path, 'wb') as f:
        fig.savefig(f, format=fmt, **kwargs)
    return path


class OutputFolderError(OSError):
    """An output folder that cannot take a command's files.

    Attributes
    ----------
    path : str
        The folder.
    reason : str
        ``'not a folder'``, ``'cannot create'``, ``'cannot write'`` or
        ``'not empty'``.
    """

    def __init__(self, message, path, reason):
        super().__init__(message)
        self.path, self.reason = path, reason

    def __str__(self):
        return self.args[0]


def check_output_folder(path, *, force=False):
    """Make sure the folder ``path`` can take new files, before any work
    is done: create it if it is missing, try to create (and remove) a file
    in it, and, unless ``force``, check that it is empty.

    Parameters
    ----------
    path : str or os.PathLike
    force : bool, optional
        Accept a folder that already holds files (they will be replaced),
        and remove the temporary files a writer stopped by SIGKILL or a
        power cut left behind (hidden ``.<name>.<8 hex digits>.tmp`` files,
        as only these writers name them).

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    OutputFolderError
        With a one-line message naming the folder and the reason.

    Examples
    --------
    >>> import os, tempfile
    >>> folder = os.path.join(tempfile.mkdtemp(), 'out')
    >>> check_output_folder(folder) == folder, os.listdir(folder)
    (True, [])
    >>> open(os.path.join(folder, 'old.txt'), 'w').close()
    >>> def refusal(path, **kw):
    ...     try:
    ...         check_output_folder(path, **kw)
    ...     except OutputFolderError as exc:
    ...         return exc.reason, str(exc).replace(exc.path, 'DIR')
    >>> refusal(folder)
    ('not empty', "the output folder 'DIR' is not empty (it holds old.txt)")
    >>> check_output_folder(folder, force=True) == folder
    True
    >>> refusal(os.path.join(folder, 'old.txt', 'sub'))    # under a file
    ('cannot create', "cannot create the output folder 'DIR': Not a directory")
    """
    path = os.fspath(path)
    if os.path.lexists(path) and not os.path.isdir(path):
        raise OutputFolderError(f"the output folder {path!r} exists and is "
                                f"not a folder", path, 'not a folder')
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise OutputFolderError(f"cannot create the output folder {path!r}: "
                                f"{exc.strerror or exc}", path,
                                'cannot create') from None
    try:
        with _interrupts_deferred():
            fd, tmp = _create_temp(path, 'nfblocks-write-test')
            os.close(fd)
            os.unlink(tmp)
    except OSError as exc:
        raise OutputFolderError(f"cannot write into the output folder "
                                f"{path!r}: {exc.strerror or exc}", path,
                                'cannot write') from None
    if force:
        for entry in os.listdir(path):
            if _LEFTOVER.match(entry):
                with contextlib.suppress(OSError):
                    os.unlink(os.path.join(path, entry))
    else:
        entries = sorted(os.listdir(path))
        if entries:
            shown = ', '.join(entries[:3]) + (
                f' and {len(entries) - 3} more' if len(entries) > 3 else '')
            raise OutputFolderError(f"the output folder {path!r} is not "
                                    f"empty (it holds {shown})", path,
                                    'not empty')
    return path
