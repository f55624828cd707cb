"""The layout of nfblocks' figures (those of ``nfblocks._plots_base._figure``).

Constrained layout measures every axes' tight bounding box, ticks
included, before each draw (and savefig draws once more to let it), which
was most of the time of a figure.  :func:`_layout` places the panels once
instead, from the extents of their texts: titles and axis labels measured
where they stand, tick labels as the axes' locators and formatters give
them (the ticks themselves are never made), the legend measured once at
the right edge.  Each side of a panel gets the room of its widest text;
between panels the room of both sides plus ``_GAP_PAD``, at the figure's
edges ``_EDGE_PAD``.  The full-scale strips stand beyond their panels
(:class:`_StripLocator`), at a gap the layout sets so that their texts
clear the panel's.
"""

from __future__ import annotations

import functools
import weakref

import numpy as np

#: The figures of :func:`_figure`: ``{fig: (nrows, ncols, width_ratios)}``
#: (nothing that refers to the figure, which would keep it alive).  Their
#: panels are the axes on a subplot spec (:func:`_grid`).
_PANELS = weakref.WeakKeyDictionary()

#: Room (points) between a figure's edge and its nearest text, and between
#: the texts of neighbouring panels (or of panels and legend).
_EDGE_PAD = 3.0
_GAP_PAD = 6.0

#: Distance (points) between an axis' tick labels, or its spine, and its
#: offset text (matplotlib's ``Axis.OFFSETTEXTPAD``).
_OFFSET_PAD = 3.0

#: The least gap between a panel and its full-scale strip, as a fraction of
#: the panel's width.
_STRIP_GAP = 0.06


class _StripLocator:
    """Where a full-scale strip stands: ``gap`` inches beyond the right
    side of its panel (default :data:`_STRIP_GAP` of the panel's width),
    ``scale`` times the panel's width, over its height.  An axes locator
    (``Axes.set_axes_locator``): the strip follows its panel."""

    def __init__(self, panel, scale, gap=None):
        self.panel, self.scale, self.gap = panel, scale, gap

    def __call__(self, ax, renderer):
        from matplotlib.transforms import Bbox
        pos = self.panel.get_position()
        width = self.panel.get_figure().get_figwidth()
        gap = _STRIP_GAP * pos.width if self.gap is None else \
            self.gap / width
        return Bbox.from_bounds(pos.x1 + gap, pos.y0,
                                self.scale * pos.width, pos.height)


class _Texts:
    """Extents (inches) of the texts of ``fig``: texts in the default
    font by :func:`_text_size`, text artists where they stand by the
    renderer of ``fig``'s canvas (:func:`_renderer`)."""

    def __init__(self, fig):
        self.fig, self.renderer = fig, _renderer(fig)
        self.ppi = self.renderer.points_to_pixels(72.0)  # pixels per inch
        self._props, self._extents = {}, {}

    def size(self, text, fontsize):
        """``(width, height, ascent)`` of ``text`` (e.g. a tick label) in
        the default font at ``fontsize``; zeros if empty."""
        if not text:
            return 0.0, 0.0, 0.0
        if fontsize not in self._props:
            from matplotlib.font_manager import FontProperties
            self._props[fontsize] = FontProperties(size=fontsize)
        return _text_size(text, self._props[fontsize], self.ppi)

    def extent(self, artist, ax=None):
        """The window extent (a ``Bbox``, in inches) of a text artist where
        it stands, relative to the upper left corner of the axes ``ax``
        (default: to the figure's lower left corner); None if it is empty
        or hidden.  Cached: a title keeps its place relative to the upper
        left corner of its axes as they move."""
        from matplotlib.transforms import Bbox
        key = (id(artist), id(ax))
        if key not in self._extents:
            bb = None
            if artist.get_visible() and artist.get_text():
                bb = artist.get_window_extent(self.renderer)
                x0, y0 = (0.0, 0.0) if ax is None else (ax.bbox.x0,
                                                        ax.bbox.y1)
                bb = Bbox.from_extents((bb.x0 - x0) / self.ppi,
                                       (bb.y0 - y0) / self.ppi,
                                       (bb.x1 - x0) / self.ppi,
                                       (bb.y1 - y0) / self.ppi)
            self._extents[key] = bb
        return self._extents[key]


@functools.lru_cache(maxsize=4096)
def _text_size(text, prop, dpi):
    """``(width, height, ascent)`` (in) of ``text`` in the font ``prop``
    (a ``FontProperties``) at ``dpi`` as matplotlib lays it out, ascent
    the height above the baseline; measured on a text artist of a figure
    of its own, by Agg, and cached, the figures of this module sharing
    most of their tick labels."""
    t, renderer = _scratch(dpi)
    t.set_text(text)
    t.set_fontproperties(prop)
    t.set_usetex(None)                          # as rcParams say now
    bb = t.get_window_extent(renderer)          # the baseline at y = 0
    return bb.width / dpi, bb.height / dpi, bb.y1 / dpi


@functools.lru_cache(maxsize=8)
def _scratch(dpi):
    """A text artist at the origin of a figure of ``dpi``, aligned on its
    baseline, and an Agg renderer of that dpi, to measure texts with."""
    from matplotlib.backends.backend_agg import RendererAgg
    from matplotlib.figure import Figure
    return (Figure(dpi=dpi).text(0, 0, '', va='baseline'),
            RendererAgg(1, 1, dpi))


def _renderer(fig):
    """The renderer of ``fig``'s canvas (Agg's, cached by the canvas and
    used by its next draw), else an Agg renderer of the same dpi."""
    get = getattr(fig.canvas, 'get_renderer', None)
    if get is not None:
        return get()
    from matplotlib.backends.backend_agg import RendererAgg
    w, h = fig.get_size_inches() * fig.dpi
    return RendererAgg(int(w), int(h), fig.dpi)


def _tick_labels(axis, texts):
    """The tick labels the axis will draw, without making its ticks.

    Returns
    -------
    list of (float, float, float, float)
        ``(p, width, height, reach)`` per label: ``p`` its position along
        the axis (0 at the left or bottom end, 1 at the other), its
        extent (in), and ``reach``, the distance (in) from the spine to
        the near side of the label (tick length out + pad).
    str
        The offset text (e.g. ``'1e-3'``), '' if none.
    float
        Its label size (points).
    """
    import matplotlib as mpl
    from matplotlib.ticker import NullLocator
    name = axis.axis_name
    v0, v1 = axis.get_view_interval()
    scale = axis.get_transform()
    t0, t1 = np.ravel(scale.transform(np.array([[v0], [v1]], dtype=float)))
    out, offset = [], ''
    size = axis.get_tick_params().get('labelsize',
                                      mpl.rcParams[f'{name}tick.labelsize'])
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 != t0):
        return out, offset, size
    minor = not isinstance(axis.get_minor_locator(), NullLocator)
    for which, locs, fmt in (
            ('major', axis.get_majorticklocs(), axis.get_major_formatter()),
            ('minor', axis.get_minorticklocs() if minor else [],
             axis.get_minor_formatter())):
        if not len(locs):
            continue
        kw = axis.get_tick_params(which=which)
        lsize = kw.get('labelsize', mpl.rcParams[f'{name}tick.labelsize'])
        length = kw.get('length', mpl.rcParams[f'{name}tick.{which}.size'])
        pad = kw.get('pad', mpl.rcParams[f'{name}tick.{which}.pad'])
        direction = kw.get('direction', mpl.rcParams[f'{name}tick.direction'])
        reach = ({'out': 1.0, 'inout': 0.5}.get(direction, 0.0) * length
                 + pad) / 72
        labels = fmt.format_ticks(locs)
        if which == 'major' and hasattr(fmt, 'get_offset'):
            offset = fmt.get_offset()
        p = (np.ravel(scale.transform(np.asarray(locs, dtype=float)
                                      .reshape(-1, 1))) - t0) / (t1 - t0)
        for pk, s in zip(p, labels):
            if s and -1e-9 <= pk <= 1 + 1e-9:
                w, h, _ = texts.size(s, lsize)
                out.append((float(pk), w, h, reach))
    return out, offset, size


def _sides(axis):
    """Which sides of ``axis`` carry its tick labels: (low, high), low the
    bottom or left."""
    import matplotlib as mpl
    name = axis.axis_name
    kw = axis.get_tick_params()
    low, high = ('labelbottom', 'labeltop') if name == 'x' else \
        ('labelleft', 'labelright')
    return (kw.get(low, mpl.rcParams[f'{name}tick.{low}']),
            kw.get(high, mpl.rcParams[f'{name}tick.{high}']))


def _reach(pieces, w, least=0.0):
    """How far (in) texts reach beyond a side of an axes of width ``w``:
    the largest ``f * w + b`` of the pieces ``(f, b)``, and ``least``
    (default 0: the axes itself)."""
    return max([least] + [f * w + b for f, b in pieces])


class _Room:
    """The room the texts of one axes take outside it (in).

    Attributes
    ----------
    above, below : list of (float, float)
        Pieces ``(f, b)`` of the texts above and below the axes: they
        reach ``f * h + b`` beyond an axes of height ``h`` (``f < 0`` for
        the tick labels along it, which reach out by what exceeds it;
        :func:`_reach`).
    left, right : list of (float, float)
        The same of the tick labels, axis labels and offset texts on each
        side, for an axes of width ``w``.
    left_title, right_title : list of (float, float)
        The same of the titles (above the axes).
    strips : list of (_StripLocator, _Room)
        The full-scale strips beyond the right side, with their rooms.
    """

    def __init__(self):
        self.above, self.below = [], []
        self.left, self.right = [], []
        self.left_title, self.right_title = [], []
        self.strips = []

    def strip_gap(self, w):
        """The gap (in) between the axes, of width ``w``, and its strips:
        at least :data:`_STRIP_GAP` of ``w``, and wide enough for the
        texts on both sides and :data:`_GAP_PAD` between them: tick labels
        by tick labels, and titles by titles (above the axes, where a
        title may reach over the other's axes)."""
        gap, pad = _STRIP_GAP * w, _GAP_PAD / 72
        for locator, room in self.strips:
            sw = locator.scale * w
            gap = max(gap, _reach(self.right, w) + _reach(room.left, sw)
                      + pad)
            if self.right_title and room.left_title:
                gap = max(gap, _reach(self.right_title, w, -w)
                          + _reach(room.left_title, sw, -sw) + pad)
        return gap

    def reach_left(self, w):
        """How far (in) the texts reach left of the axes, of width ``w``."""
        return _reach(self.left + self.left_title, w)

    def reach_right(self, w, gap=None):
        """How far (in) the texts, and the strips with theirs, reach right
        of the axes, of width ``w``, the strips ``gap`` beyond it (default
        :meth:`strip_gap`)."""
        out = _reach(self.right + self.right_title, w)
        if self.strips and gap is None:
            gap = self.strip_gap(w)
        for locator, room in self.strips:
            sw = locator.scale * w
            out = max(out, gap + sw + room.reach_right(sw))
        return out


def _title(ax, loc):
    """The title artist of ``ax`` at ``loc``, None if it has no text."""
    from matplotlib.text import Text
    s = ax.get_title(loc=loc)
    hits = [t for t in ax.get_children() if isinstance(t, Text)
            and t.get_text() == s and t.get_ha() == loc] if s else []
    return hits[0] if hits else None


def _room(ax, texts):
    """The :class:`_Room` of the texts of ``ax``: tick labels, axis
    labels, offset texts and titles (not those of its child axes), placed
    as matplotlib places them."""
    room = _Room()
    # the x axis: tick labels below (or above), the axis label and the
    # offset text beyond them; the end labels' halves beyond the sides
    ticks, offset, size = _tick_labels(ax.xaxis, texts)
    low, high = _sides(ax.xaxis)
    band = max((r + h for _, _, h, r in ticks), default=0.0)
    for p, w, _, _ in ticks:
        room.left.append((-p, w / 2))
        room.right.append((p - 1, w / 2))
    bb = texts.extent(ax.xaxis.label)
    xl = 0.0 if bb is None else ax.xaxis.labelpad / 72 + bb.height
    if bb is not None:                          # centred under the axes
        room.left.append((-0.5, bb.width / 2))
        room.right.append((-0.5, bb.width / 2))
    ow, oh, _ = texts.size(offset, size)        # at the right end, below
    off = _OFFSET_PAD / 72 + oh if oh else 0.0
    room.left.append((-1.0, ow))
    label_bottom = ax.xaxis.get_label_position() == 'bottom'
    room.below.append((0.0, (band if low else 0.0) + max(
        xl if label_bottom else 0.0, off if low else 0.0)))
    on_top = (band if high else 0.0) + (0.0 if label_bottom else xl)
    # the y axis: tick labels left (or right), the axis label beyond them;
    # the end labels' halves above and below, the offset text on top
    ticks, offset, size = _tick_labels(ax.yaxis, texts)
    low, high = _sides(ax.yaxis)
    band = max((r + w for _, w, _, r in ticks), default=0.0)
    for p, _, h, _ in ticks:
        room.below.append((-p, h / 2))
        room.above.append((p - 1, h / 2))
    bb = texts.extent(ax.yaxis.label)
    yl = 0.0 if bb is None else ax.yaxis.labelpad / 72 + bb.width
    label_left = ax.yaxis.get_label_position() == 'left'
    room.left.append((0.0, (band if low else 0.0)
                      + (yl if label_left else 0.0)))
    room.right.append((0.0, (band if high else 0.0)
                       + (0.0 if label_left else yl)))
    ow, _, oa = texts.size(offset, size)        # its baseline _OFFSET_PAD up
    if oa:
        on_top = max(on_top, _OFFSET_PAD / 72 + oa)
        room.right.append((-1.0, ow))
    # the titles: where they stand above the axes (their baseline
    # titlepad above it), raised above what is on top of it as matplotlib
    # raises them; one wider than its axes reaches beyond the side it is
    # not aligned to
    rise = 0.0
    for loc, fl, fr in (('left', None, -1.0), ('center', -0.5, -0.5),
                        ('right', -1.0, None)):
        title = _title(ax, loc)
        bb = None if title is None else texts.extent(title, ax)
        if bb is None:
            continue
        rise = max(rise, bb.y1)
        share = 0.5 if loc == 'center' else 1.0
        if fl is not None:
            room.left_title.append((fl, share * bb.width))
        if fr is not None:
            room.right_title.append((fr, share * bb.width))
    room.above.append((0.0, on_top + rise))
    return room


def _panel_room(ax, texts):
    """The :class:`_Room` of a panel with its full-scale strips (child
    axes placed by a :class:`_StripLocator`; other child axes, insets
    inside the panel, take no room): their heights above and below are
    the panel's too."""
    room = _room(ax, texts)
    for child in ax.child_axes:
        locator = child.get_axes_locator()
        if isinstance(locator, _StripLocator):
            child.apply_aspect(locator(child, texts.renderer))  # placed now
            c = _room(child, texts)
            room.above += c.above               # over the same height
            room.below += c.below
            room.strips.append((locator, c))
    return room


def _grid(fig, nrows, ncols):
    """The panels of a figure of :func:`_figure`, shape (nrows, ncols)."""
    grid = np.empty((nrows, ncols), dtype=object)
    for ax in fig.axes:
        spec = ax.get_subplotspec()
        if spec is not None:
            grid[spec.rowspan.start, spec.colspan.start] = ax
    return grid


def _largest(size, room, most):
    """The largest ``x`` in (0, ``most``] with ``size(x)[-1] <= room``
    (``size`` nondecreasing in ``x``; by bisection, to ``most / 2**24``),
    at least ``most / 20``."""
    lo, hi = 0.0, most
    for _ in range(24):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if size(mid)[-1] <= room else (lo, mid)
    return max(lo, most / 20)


def _suptitle(fig):
    """The figure title (the text artist, one of ``fig.texts``), None if
    there is none."""
    if not hasattr(fig, 'get_suptitle'):        # matplotlib < 3.8
        sup = getattr(fig, '_suptitle', None)
        return sup if sup is not None and sup.get_text() else None
    text = fig.get_suptitle()
    hits = [t for t in fig.texts if text and t.get_text() == text]
    return hits[0] if hits else None


def _layout(fig, legend):
    """Place the panels of a figure of :func:`_figure` with
    ``fig.subplots_adjust``, and their full-scale strips: every text of
    every panel and strip inside the figure and clear of the other
    panels, the figure title at the top, the legend in a column of its
    own at the right edge.

    The room of the texts (:func:`_panel_room`) is measured where they
    are when called; the panels are placed again while their tick labels
    change with their sizes (three times at most).  Nothing is recomputed
    at draw time: a figure changed afterwards may need
    ``fig.subplots_adjust`` again.
    """
    nrows, ncols, ratios = _PANELS[fig]
    grid = _grid(fig, nrows, ncols)
    W, H = (float(v) for v in fig.get_size_inches())
    texts = _Texts(fig)
    edge, gap = _EDGE_PAD / 72, _GAP_PAD / 72
    if legend is not None:      # at the right edge: its column from x0 on
        x0 = legend.get_window_extent(texts.renderer).x0 / texts.ppi
        side = gap + (W - x0)
    else:
        side = edge
    sup = _suptitle(fig)
    bb = None
    if sup is not None:         # at the top, _EDGE_PAD below the edge
        sup.set_y(1 - edge / H)
        sup.set_va('top')
        bb = texts.extent(sup)
    top = edge + (0.0 if bb is None else bb.height + gap)
    last = None
    for _ in range(3):
        rooms = [[_panel_room(ax, texts) for ax in row] for row in grid]
        # rows: the largest height h that fits, with the texts above and
        # below each row
        def heights(h):
            above = [max(_reach(r.above, h) for r in row) for row in rooms]
            below = [max(_reach(r.below, h) for r in row) for row in rooms]
            vgap = max((below[i] + above[i + 1] for i in range(nrows - 1)),
                       default=0.0) + gap
            t, b = top + above[0], edge + below[-1]
            return t, b, vgap, t + nrows * h + (nrows - 1) * vgap + b

        h = _largest(heights, H, H / nrows)
        t, b, vgap, _ = heights(h)

        # columns: w_c = ratio_c * u, the largest u that fits the width;
        # the strips of a column at one gap
        def strip_gap(c, w):
            return max(row[c].strip_gap(w) for row in rooms)

        def left_of(c, w):
            return max(row[c].reach_left(w) for row in rooms)

        def right_of(c, w):
            g = strip_gap(c, w)
            return max(row[c].reach_right(w, g) for row in rooms)

        def widths(u):
            w = [r * u for r in ratios]
            left = edge + left_of(0, w[0])
            hgap = max((right_of(c, w[c]) + left_of(c + 1, w[c + 1])
                        for c in range(ncols - 1)), default=0.0) + gap
            right = right_of(ncols - 1, w[-1]) + side
            return left, hgap, right, \
                left + sum(w) + (ncols - 1) * hgap + right

        u = _largest(widths, W, W / sum(ratios))
        left, hgap, right, _ = widths(u)
        params = dict(left=left / W, right=1 - right / W, bottom=b / H,
                      top=1 - t / H, hspace=vgap / h,
                      wspace=hgap / (u * sum(ratios) / ncols))
        fig.subplots_adjust(**params)
        for c in range(ncols):
            g = strip_gap(c, ratios[c] * u)
            for row in rooms:
                for locator, _ in row[c].strips:
                    locator.gap = g
        if last is not None and all(abs(params[k] - last[k]) < 1e-9
                                    for k in params):
            break
        last = params
