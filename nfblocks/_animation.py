"""The arm in motion: :func:`animate_arm` (a GIF or MP4 of a run) and
:func:`plot_arm` (one instant of it as a figure).

Both draw a planar arm (any :class:`~nfblocks.PlanarArm`) from a
closed-loop response: the links from the joint angles ``q[i]``, the
actual tip's recent path (its trail) and, when the response has the
reference ``qd[i]``, the desired tip path with a marker at the current
desired tip.  Positions come from :meth:`~nfblocks.PlanarArm.
joint_positions`, the forward kinematics of the model.

Reading of ours (the paper draws no arm): the joint angles are relative,
``q[0]`` the angle of link 1 from the horizontal ``x`` axis and ``q[i]``
that of link ``i + 1`` from link ``i`` (the convention of
:class:`~nfblocks.PlanarArm`, whose gravity term ``G = dP/dq`` has
``P = g sum_k m_k y_k``), and the plot's ``y`` axis points up, so gravity
points down the ``y`` axis (the arrow ``g`` in the plot).
"""

from __future__ import annotations

import contextlib
import io
import math
import numbers
import os

import numpy as np

from ._checks import real

__all__ = ['animate_arm', 'plot_arm']

#: Suffixes :func:`animate_arm` writes, and the matplotlib writer of each.
_WRITERS = {'.gif': 'pillow', '.mp4': 'ffmpeg'}


# ---------------------------------------------------------------- checks

def _trail(trail):
    if trail is None:
        return None
    if isinstance(trail, (bool, np.bool_)) or not isinstance(
            trail, (numbers.Real, np.integer, np.floating)):
        raise TypeError(f"trail must be a number of seconds or None, got "
                        f"{trail!r}")
    v = float(trail)
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"trail must be a finite number of seconds >= 0 "
                         f"(or None: the whole path), got {trail!r}")
    return v


def _writer_for(path):
    """The matplotlib writer name for ``path``'s suffix; refuse others, and
    ``.mp4`` where ffmpeg is missing."""
    try:
        path = os.fspath(path)
    except TypeError:
        raise TypeError(f"path must be a file name (str or path-like), got "
                        f"{path!r}") from None
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in _WRITERS:
        raise ValueError(f"path must end in .gif or .mp4 (the formats "
                         f"animate_arm writes), got {path!r}")
    name = _WRITERS[suffix]
    if name == 'ffmpeg':
        from matplotlib import animation
        if not animation.writers.is_available('ffmpeg'):
            raise RuntimeError(
                f"cannot write {path!r}: .mp4 needs ffmpeg, which is not "
                f"installed (matplotlib finds no 'ffmpeg' program; see "
                f"rcParams['animation.ffmpeg_path']); install ffmpeg, or "
                f"write a .gif instead (Pillow, which comes with matplotlib)")
    return path, name


def _model(model):
    from .models.arm import PlanarArm
    if not isinstance(model, PlanarArm):
        raise TypeError(f"model must be a PlanarArm (TwoLinkArm, "
                        f"ThreeLinkArm, ...: a planar chain with link "
                        f"lengths), got {model!r}")
    return model


def _rows(values, what):
    a = np.asarray(values, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2:
        raise ValueError(f"the response must hold one trace; its {what} "
                         f"have shape {a.shape}")
    return a


def _find(labels, names):
    """Indices of ``names`` in ``labels``, or None unless all are there."""
    labels = list(labels or [])
    if all(s in labels for s in names):
        return [labels.index(s) for s in names]
    return None


def _shown(labels, limit=12):
    labels = list(labels or [])
    text = ', '.join(labels[:limit])
    return f'[{text}' + (f', ... ({len(labels)} in all)]'
                         if len(labels) > limit else ']')


def _joint_angles(resp, n):
    """``(n, K)`` joint angles of ``resp``: outputs ``q[i]``, else states
    ``plant_q[i]`` (the plant's states inside a loop), else states
    ``q[i]`` (a plant simulated alone)."""
    names = [f'q[{i}]' for i in range(n)]
    outs = list(resp.output_labels or [])
    idx = _find(outs, names)
    if idx is not None:
        return _rows(resp.outputs, 'outputs')[idx]
    states = list(resp.state_labels or [])
    for prefix in ('plant_', ''):
        idx = _find(states, [prefix + s for s in names])
        if idx is not None:
            return _rows(resp.states, 'states')[idx]
    have = sum(1 for s in outs if s.startswith('q['))
    if have:
        raise ValueError(f"the response has {have} joint angles q[i] but "
                         f"the model has {n} joints")
    raise ValueError(
        f"the response has no joint angles: no outputs q[0]..q[{n - 1}] "
        f"and no states plant_q[0]..plant_q[{n - 1}] or q[0]..q[{n - 1}]; "
        f"its outputs are {_shown(outs)} and its states {_shown(states)}")


def _prepare(response, model, desired):
    """``(time, q, qd)`` of a response (``qd`` None when not drawn)."""
    import control as ct
    if not isinstance(response, ct.TimeResponseData):
        raise TypeError(f"response must be a control.TimeResponseData (the "
                        f"result of nfblocks.simulate), got {response!r}")
    model = _model(model)
    time = np.asarray(response.time, dtype=float).reshape(-1)
    if time.size == 0 or not np.all(np.isfinite(time)) or \
            np.any(np.diff(time) <= 0):
        raise ValueError("the response's time grid must be finite and "
                         "strictly increasing")
    q = _joint_angles(response, model.n)
    qd = None
    if desired:
        idx = _find(response.output_labels,
                    [f'qd[{i}]' for i in range(model.n)])
        if idx is not None:
            qd = _rows(response.outputs, 'outputs')[idx]
    return time, q, qd


def _frame_times(time, fps, speed, frames):
    """The simulated times of the frames."""
    t0, t1 = float(time[0]), float(time[-1])
    if frames is None:
        step = speed / fps
        count = int(math.floor((t1 - t0) / step + 1e-9)) + 1
        return t0 + step * np.arange(count)
    if isinstance(frames, (numbers.Integral, np.integer)) and \
            not isinstance(frames, (bool, np.bool_)):
        if frames < 1:
            raise ValueError(f"frames must be >= 1 (a number of frames) or "
                             f"a sequence of times, got {frames!r}")
        return np.linspace(t0, t1, int(frames)) if frames > 1 else \
            np.array([t0])
    try:
        times = np.array(frames, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"frames must be a number of frames or a sequence "
                        f"of times (s), got {frames!r}") from None
    if times.ndim != 1 or times.size == 0:
        raise ValueError(f"frames must be a non-empty 1-D sequence of "
                         f"times, got shape {times.shape}")
    tol = 1e-9 * max(1.0, abs(t0), abs(t1))
    if not np.all(np.isfinite(times)) or times.min() < t0 - tol or \
            times.max() > t1 + tol:
        raise ValueError(f"frames must be times within the response's "
                         f"{t0:g}..{t1:g} s")
    return np.clip(times, t0, t1)


def _instant(time, t):
    """``t`` as a float, refused unless within the time grid."""
    if isinstance(t, (bool, np.bool_)) or not isinstance(
            t, (numbers.Real, np.integer, np.floating)):
        raise TypeError(f"t must be a time in seconds, got {t!r}")
    v = float(t)
    if not (math.isfinite(v) and time[0] <= v <= time[-1]):
        raise ValueError(f"t must be within the response's {time[0]:g}.."
                         f"{time[-1]:g} s, got {t!r}")
    return v


# ---------------------------------------------------------------- drawing

class _Scene:
    """The artists of one arm plot and how to set them for a time ``t``."""

    def __init__(self, ax, model, time, q, qd, trail, title):
        self.model, self.time, self.q, self.qd = model, time, q, qd
        self.trail = trail
        self.tips = model.joint_positions(q.T)[:, -1]      # (K, 2)
        reach = float(sum(model.lengths))
        lim = 1.1 * reach
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect('equal')
        ax.set_xlabel('x (m)')
        ax.set_ylabel('y (m)')
        ax.grid(True, alpha=0.3)
        if title:
            ax.set_title(title, fontsize=10)
        self.artists = {}
        if qd is not None:
            path = model.joint_positions(qd.T)[:, -1]
            self.artists['desired_path'], = ax.plot(
                path[:, 0], path[:, 1], '-', color='k', alpha=0.22, lw=1.5,
                gid='desired_path', label='desired tip path')
            self.artists['desired_tip'], = ax.plot(
                [], [], 'o', mfc='none', mec='C3', mew=1.5, ms=9,
                gid='desired_tip', label='desired tip')
        self.artists['trail'], = ax.plot(
            [], [], '-', color='C0', alpha=0.55, lw=1.2, gid='trail',
            label='tip trail')
        self.artists['arm'], = ax.plot(
            [], [], '-o', color='C0', lw=3.5, ms=6, mfc='white', mew=1.5,
            markevery=slice(1, None), gid='arm', label='arm')
        ax.plot([0.0], [0.0], 's', color='0.2', ms=9, zorder=1.9)  # base
        if model.g > 0:
            ax.annotate('', xy=(0.93, 0.06), xytext=(0.93, 0.18),
                        xycoords='axes fraction',
                        arrowprops=dict(arrowstyle='->', color='0.3'))
            ax.text(0.955, 0.12, 'g', transform=ax.transAxes, color='0.3',
                    va='center')
        self.artists['time'] = ax.text(0.03, 0.97, '', transform=ax.transAxes,
                                       va='top', family='monospace',
                                       gid='time')
        ax.legend(loc='lower left', fontsize=7, framealpha=0.8)
        # fixed margins (no layout engine: it would cost a draw per frame)
        ax.figure.subplots_adjust(left=0.15, right=0.97, bottom=0.11,
                                  top=0.93 if title else 0.97)

    def moving(self):
        """The artists a frame changes."""
        return [a for k, a in self.artists.items() if k != 'desired_path']

    def _at(self, values, t):
        return np.array([np.interp(t, self.time, row) for row in values])

    def draw(self, t):
        """Set the artists for the simulated time ``t``; return them."""
        a = self.artists
        points = self.model.joint_positions(self._at(self.q, t))
        a['arm'].set_data(points[:, 0], points[:, 1])
        start = -np.inf if self.trail is None else t - self.trail
        sel = (self.time >= start) & (self.time < t)
        trail = np.vstack([self.tips[sel], points[-1:]])
        a['trail'].set_data(trail[:, 0], trail[:, 1])
        if self.qd is not None:
            tip = self.model.joint_positions(self._at(self.qd, t))[-1]
            a['desired_tip'].set_data([tip[0]], [tip[1]])
        a['time'].set_text(f't = {t:.2f} s')
        return list(a.values())


def _figure(figsize, pyplot):
    """A figure with one axes: a pyplot one, or a bare
    :class:`~matplotlib.figure.Figure` (no window, nothing to close, and
    drawn once per frame when saved: a pyplot canvas draws each frame of a
    saved animation twice)."""
    if pyplot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=figsize)
    else:
        from matplotlib.figure import Figure
        fig = Figure(figsize=figsize)
        ax = fig.subplots()
    return fig, ax


# ---------------------------------------------------------------- public

def animate_arm(response, model, *, path=None, fps=20.0, speed=1.0,
                frames=None, trail=2.0, desired=True, title=None, dpi=80,
                figsize=(4.8, 4.8)):
    """Animate a planar arm through a closed-loop run.

    Each frame draws the arm at one simulated instant: the links from the
    joint angles (interpolated linearly between the response's time
    points, which need not line up with the frames), the actual tip's
    trail, the desired tip path (faint, the whole of it) with a marker at
    the current desired tip, and a time stamp; equal aspect, the limits
    set by the total reach ``sum(model.lengths)``.

    Parameters
    ----------
    response : control.TimeResponseData
        A run with outputs ``q[i]`` (the loops of
        :func:`~nfblocks.closed_loop` expose them), or else states
        ``plant_q[i]`` (the plant's states in a loop) or ``q[i]`` (a plant
        simulated alone); one per joint of ``model``.  Outputs ``qd[i]``,
        when present, give the desired path.
    model : PlanarArm
        The arm (any number of links), for its link lengths.
    path : str or path-like, optional
        Also save the animation: ``.gif`` with matplotlib's
        ``PillowWriter``, ``.mp4`` with its ``FFMpegWriter`` (needs
        ffmpeg).  The file is written under a temporary name in its folder
        and renamed into place when complete
        (:func:`nfblocks._files.atomic_path`), so an existing file is only
        ever replaced by a complete one.
    fps : float, optional
        Frames per second of playback (default 20).
    speed : float, optional
        Simulated seconds per second of playback (default 1: real time;
        3: three times faster).  A frame is drawn every ``speed / fps``
        simulated seconds, from the first time point: ``floor((t_end -
        t_0) fps / speed) + 1`` frames.
    frames : int or sequence of float, optional
        Instead: this many frames spread evenly over the whole run (first
        and last time point included), or the simulated times (s) of the
        frames.  Playback is still at ``fps``.
    trail : float or None, optional
        Seconds of the tip's past path to draw (default 2; 0: none; None:
        all of it since the start).
    desired : bool, optional
        Draw the desired path and tip when the response has outputs
        ``qd[i]`` (default True; skipped when it has none).
    title : str, optional
        Axes title.
    dpi : float, optional
        Resolution of the saved frames (default 80: a 384 x 384 pixel GIF
        at the default size).
    figsize : (float, float), optional
        Figure size in inches.

    Returns
    -------
    matplotlib.animation.FuncAnimation
        On a bare :class:`~matplotlib.figure.Figure` (not pyplot's: no
        window opens, headless or not, and there is nothing to close); in
        a notebook, ``IPython.display.HTML(anim.to_jshtml())`` plays it.
        Three attributes are added: ``figure`` (the figure), ``times``
        (the simulated time of each frame, s) and ``draw_frame(k)``, which
        sets the artists to frame ``k`` and returns them.  The artists
        carry gids ``'arm'`` (base, joints and tip, in that order),
        ``'trail'``, ``'desired_path'``, ``'desired_tip'`` and ``'time'``.

    Raises
    ------
    ValueError
        A ``path`` not ending in ``.gif`` or ``.mp4``; a response without
        the joint angles of ``model`` (the message names what it has).
    RuntimeError
        A ``.mp4`` path where ffmpeg is not installed.
    TypeError
        A response that is not a ``TimeResponseData``, a model that is not
        a ``PlanarArm``.

    See Also
    --------
    plot_arm : one instant, as a static figure.

    Notes
    -----
    Reading of ours (the paper draws no arm): the joint angles are
    relative, ``q[0]`` measured from the horizontal ``x`` axis and
    ``q[i]`` from link ``i``, the convention of
    :class:`~nfblocks.PlanarArm` (link ``k`` ends at ``sum_{j <= k} a_j
    (cos th_j, sin th_j)`` with ``th_j = q[0] + ... + q[j]``); the plot's
    ``y`` axis points up, so gravity points down the ``y`` axis.

    Examples
    --------
    The CT-PD loop of the paper's arm for 0.2 s, one frame every 0.02
    simulated seconds (``fps / speed = 50`` frames per simulated second),
    written as a GIF:

    >>> import os, tempfile
    >>> from PIL import Image
    >>> import nfblocks as nfb
    >>> arm = nfb.TwoLinkArm()
    >>> loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    >>> resp = nfb.simulate(loop, 0.2, backend='scheduled')
    >>> path = os.path.join(tempfile.mkdtemp(), 'arm.gif')
    >>> anim = animate_arm(resp, arm, path=path, fps=10, speed=0.2)
    >>> len(anim.times), Image.open(path).n_frames
    (11, 11)
    >>> anim.times[:3].round(6).tolist()
    [0.0, 0.02, 0.04]
    """
    if path is not None:                   # refused before any drawing
        path, writer_name = _writer_for(path)
    fps = real('fps', fps, positive=True)
    speed = real('speed', speed, positive=True)
    dpi = real('dpi', dpi, positive=True)
    trail = _trail(trail)
    time, q, qd = _prepare(response, model, desired)
    times = _frame_times(time, fps, speed, frames)
    from matplotlib import animation
    fig, ax = _figure(figsize, pyplot=False)
    scene = _Scene(ax, model, time, q, qd, trail, title)

    def draw_frame(k):
        return scene.draw(float(times[k]))

    anim = animation.FuncAnimation(
        fig, draw_frame, frames=len(times), interval=1000.0 / fps,
        blit=False, cache_frame_data=False, repeat=True)
    anim.figure, anim.times, anim.draw_frame = fig, times, draw_frame
    draw_frame(0)
    if path is not None:
        _save(anim, scene, path, writer_name, fps, dpi)
    return anim


def _gif_writer(fps):
    """matplotlib's ``PillowWriter``, made to give every frame the same
    palette: one median-cut palette from the first, middle and last frames
    (the frames share their colours: a still background and artists of
    fixed colours), each frame mapped onto it without dithering.  Pillow
    would otherwise quantize each frame on its own, which takes most of
    the time of writing a GIF."""
    from matplotlib.animation import PillowWriter

    class _SharedPaletteWriter(PillowWriter):
        def finish(self):
            from PIL import Image
            frames = getattr(self, '_frames', None)
            if frames and all(f.mode == 'RGB' for f in frames):
                sample = [frames[0], frames[len(frames) // 2], frames[-1]]
                w, h = frames[0].size
                board = Image.new('RGB', (w, h * len(sample)))
                for i, f in enumerate(sample):
                    board.paste(f, (0, i * h))
                palette = board.quantize(colors=256)
                self._frames = [f.quantize(palette=palette,
                                           dither=Image.Dither.NONE)
                                for f in frames]
            super().finish()

    return _SharedPaletteWriter(fps=fps)


def _save(anim, scene, path, writer_name, fps, dpi):
    from matplotlib import animation
    from ._files import atomic_path
    writer = _gif_writer(fps) if writer_name == 'pillow' \
        else animation.FFMpegWriter(fps=fps)
    with atomic_path(path) as tmp, _backdrop(anim.figure, scene, dpi):
        try:
            anim.save(tmp, writer=writer, dpi=dpi)
        except Exception as exc:
            # a writer whose clean-up fails after Ctrl-C (Pillow with no
            # frame yet) would hide the interrupt: raise the interrupt
            if isinstance(exc.__context__, KeyboardInterrupt):
                raise exc.__context__ from None
            raise


@contextlib.contextmanager
def _backdrop(fig, scene, dpi):
    """While saving: the parts that do not move (axes, ticks, legend,
    desired path, ...) rendered once, at the saving ``dpi``, as an image
    behind the figure, and hidden, so each frame draws only the arm, its
    trail, the desired tip and the time stamp (several times quicker; the
    frames look the same, except that the moving parts are drawn over the
    legend rather than under it)."""
    moving = scene.moving()
    for a in moving:
        a.set_visible(False)
    try:
        buf = io.BytesIO()
        fig.savefig(buf, format='rgba', dpi=dpi)
    finally:
        for a in moving:
            a.set_visible(True)
    w, h = fig.get_size_inches()
    image = np.frombuffer(buf.getbuffer(), np.uint8).reshape(
        int(h * dpi), int(w * dpi), 4)
    still = [fig.patch] + [c for ax in fig.axes for c in ax.get_children()
                           if c not in moving]
    shown = [a.get_visible() for a in still]
    backdrop = None
    try:
        for a in still:
            a.set_visible(False)
        backdrop = fig.add_artist(_Image(image))
        yield
    finally:
        if backdrop is not None:
            backdrop.remove()
        for a, v in zip(still, shown):
            a.set_visible(v)


def _Image(rgba):
    """An artist drawing the RGBA image ``rgba`` (top row first) at the
    bottom-left corner of the canvas, pixel for pixel (``figimage`` would
    resample it, at a cost of several milliseconds a frame)."""
    from matplotlib.artist import Artist

    class Image(Artist):
        zorder = -100

        def __init__(self, rgba):
            super().__init__()
            self._rgba = np.ascontiguousarray(rgba[::-1])   # bottom row first

        def draw(self, renderer):
            if not self.get_visible():
                return
            gc = renderer.new_gc()
            renderer.draw_image(gc, 0, 0, self._rgba)
            gc.restore()

    return Image(rgba)


def plot_arm(response, model, t=None, *, path=None, trail=2.0, desired=True,
             title=None, dpi=110, figsize=(4.8, 4.8)):
    """The arm at one instant of a run, as a static figure: a frame of
    :func:`animate_arm`.

    Parameters
    ----------
    response : control.TimeResponseData
        As for :func:`animate_arm`.
    model : PlanarArm
    t : float, optional
        Simulated time (s), within the response's time grid (the joint
        angles are interpolated linearly); default its last time point.
    path : str or path-like, optional
        Also save the figure (format from the extension: ``.png``,
        ``.svg``, ``.pdf``, ...), under a temporary name renamed into place
        when complete (:func:`nfblocks._files.savefig`).
    trail, desired, title, figsize
        As for :func:`animate_arm`.
    dpi : float, optional
        Resolution of the saved file (default 110).

    Returns
    -------
    matplotlib.figure.Figure
        A pyplot figure; its artists carry the gids of :func:`animate_arm`.

    Notes
    -----
    The reading of the angles and of gravity is that of
    :func:`animate_arm`.

    Examples
    --------
    >>> import numpy as np
    >>> import matplotlib.pyplot as plt
    >>> import nfblocks as nfb
    >>> arm = nfb.TwoLinkArm()
    >>> loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    >>> resp = nfb.simulate(loop, 0.2, backend='scheduled')
    >>> fig = plot_arm(resp, arm, 0.1)
    >>> tip = [l for l in fig.axes[0].lines if l.get_gid() == 'arm'][0]
    >>> q = [np.interp(0.1, resp.time, nfb.plotting.signal(resp, f'q[{i}]'))
    ...      for i in range(2)]
    >>> np.allclose(tip.get_xydata()[-1], arm.joint_positions(q)[-1])
    True
    >>> plt.close(fig)
    """
    if path is not None:
        try:
            path = os.fspath(path)
        except TypeError:
            raise TypeError(f"path must be a file name (str or path-like), "
                            f"got {path!r}") from None
    dpi = real('dpi', dpi, positive=True)
    trail = _trail(trail)
    time, q, qd = _prepare(response, model, desired)
    t = float(time[-1]) if t is None else _instant(time, t)
    fig, ax = _figure(figsize, pyplot=True)
    try:
        _Scene(ax, model, time, q, qd, trail, title).draw(float(t))
        if path is not None:
            from ._files import savefig
            savefig(fig, path, dpi=dpi)
    except BaseException:
        import matplotlib.pyplot as plt
        plt.close(fig)
        raise
    return fig
