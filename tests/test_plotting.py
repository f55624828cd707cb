"""nfblocks.plotting: every figure on a scenario run, the README's hand-built
loop, a three-link loop and a dict of runs; the full-scale strips of the
error plot; the weight norms against the hopping bound of eq. (31); the
fixed layout (every text inside the figure, no panel over another, the
legend clear of them all, one draw per save) for 1 to 6 joints; bad input;
the lazy import."""

import io
import os
import subprocess
import sys

import numpy as np
import pytest
import control as ct

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt             # noqa: E402

import nfblocks as nfb                      # noqa: E402
from nfblocks import plotting               # noqa: E402
from nfblocks.paper import scenarios as sc  # noqa: E402

T = 0.5
#: An event window inside the short runs (the scenarios' own windows start
#: at 5 s and 10 s, beyond these horizons).
WINDOW, WINDOW_LABEL = (0.2, 0.4), 'load drop 0.2-0.4 s'


def sig(resp, name):
    return resp.outputs[resp.output_labels.index(name)]


def run(loop, horizon=T, **kw):
    return nfb.simulate(loop, horizon, backend='scheduled', **kw)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close('all')


@pytest.fixture(scope='module')
def scenario3():
    """Scenario 3, NFN and CT-PD: ``({label: response}, nfn Scenario)``."""
    nfn, ctpd = sc.build(3, 'nfn', T=T), sc.build(3, 'ctpd', T=T)
    return ({'NFN': nfn.simulate(backend='scheduled'),
             'CT-PD': ctpd.simulate(backend='scheduled')}, nfn)


def readme_loop():
    """The README's hand-built loop: outputs e[i] and tau[i] only; returns
    (loop, its NFN block)."""
    arm = nfb.TwoLinkArm()
    nfn = nfb.nfn_estimator([[-35, -15, 30, 75, 100],
                             [10, 20, 75, 110, 170]], [1.8, 1.5],
                            modification=None)
    blocks = [nfb.arm_plant(arm), nfb.sinusoid_reference(),
              nfb.filtered_error(5.0), nfn,
              nfb.torque_sum(20.0, robust=False)]
    outs = ['e[0]', 'e[1]', 'tau[0]', 'tau[1]']
    loop = ct.interconnect(blocks, outlist=outs, outputs=outs,
                           inplist=['plant.tau_d[0]', 'plant.tau_d[1]'],
                           inputs=['tau_d[0]', 'tau_d[1]'],
                           ignore_outputs=['de[0]', 'de[1]'])
    return loop, nfn


@pytest.fixture(scope='module')
def readme():
    loop, nfn = readme_loop()
    return run(loop), loop, nfn


@pytest.fixture(scope='module')
def three_link():
    """NFN (no hopping) and CT-PD on the three-link arm of
    examples/three_link_nfn.py: ``({label: response}, nfn loop)``."""
    arm = nfb.ThreeLinkArm(m=(1.0, 1.0, 0.5), a=(1.0, 0.8, 0.5))
    plant = nfb.arm_plant(arm)
    n = sum(1 for s in plant.output_labels if s.startswith('q['))
    nfn = nfb.nfn_estimator([[-40, -15, 30, 75, 110], [-20, 0, 25, 50, 80],
                             [-10, -2, 5, 12, 20]], Df=[1.8, 1.5, 1.5],
                            modification=None)
    loop = nfb.closed_loop(plant, nfn, reference(n),
                           robust=nfb.robust_term('linear', 300.0, n=n))
    ctpd = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
                           reference(n))
    return {'NFN': run(loop), 'CT-PD': run(ctpd)}, loop


def reference(n):
    """q_d = [sin t, cos t, sin t] (examples/three_link_nfn.py)."""
    return nfb.sinusoid_reference(phase=[0.0, np.pi / 2, 0.0], n=n)


@pytest.fixture(scope='module')
def scenario1():
    """Scenario 1 NFN from rest (e2(0) = 1 rad) and from the reference."""
    rest = sc.build(1, 'nfn', T=T)
    onref = sc.build(1, 'nfn', T=T, start_on_reference=True)
    return (rest.simulate(backend='scheduled'), rest,
            onref.simulate(backend='scheduled'))


# ------------------------------------------------------- shared assertions

def legend_texts(fig):
    assert len(fig.legends) == 1, 'one figure legend'
    assert all(ax.get_legend() is None for ax in fig.axes)
    return [t.get_text() for t in fig.legends[0].get_texts()]


def check_style(fig):
    """The module style: figure width, font sizes, one figure legend that
    overlaps no axes (nor any full-scale strip)."""
    st = plotting.STYLE
    assert fig.get_figwidth() == st['width']
    fig.canvas.draw()
    leg = fig.legends[0].get_window_extent()
    for ax in fig.axes:
        assert ax.xaxis.label.get_size() == st['font_size']
        assert ax.yaxis.label.get_size() == st['font_size']
        title = ax.get_title(loc='left')
        if title:
            (text,) = [t for t in ax.get_children() if isinstance(
                t, matplotlib.text.Text) and t.get_text() == title]
            assert text.get_size() == st['title_size']
        for a in [ax] + ax.child_axes:
            assert not leg.overlaps(a.get_window_extent()), \
                'the legend covers an axes'
    check_layout(fig)


#: Slack (pixels) of the containment checks below: extents are rounded to
#: pixels when drawn.
PX = 0.5


def inside(box, fig):
    f = fig.bbox
    return (box.x0 >= f.x0 - PX and box.y0 >= f.y0 - PX
            and box.x1 <= f.x1 + PX and box.y1 <= f.y1 + PX)


def parts(ax, renderer):
    """The boxes of an axes (not of its child axes): the axes, its axes'
    texts (tick labels, offset texts, labels), its titles."""
    out = [ax.get_window_extent(renderer)]
    for axis in (ax.xaxis, ax.yaxis):
        box = axis.get_tightbbox(renderer)
        if box is not None:
            out.append(box)
    return out + [t.get_window_extent(renderer) for t in ax.get_children()
                  if isinstance(t, matplotlib.text.Text) and t.get_text()]


def check_layout(fig, slack=0.1):
    """The layout, after a draw: every panel's texts (tick labels,
    offset texts, titles, axis labels) and those of its full-scale strip
    inside the figure; no two panels' tight boxes overlapping, nor a
    strip's its panel's texts; the figure title above every panel; the
    legend inside the figure and clear of every panel and strip, texts
    included; no more than ``slack`` inches between the outermost texts
    and the figure's edges, nor between vertically adjacent panels."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    full = {ax: ax.get_tightbbox(r) for ax in fig.axes}      # with strips
    for ax, box in full.items():
        assert inside(box, fig), (ax.get_title(loc='left'), box, fig.bbox)
        for strip in ax.child_axes:
            assert inside(strip.get_tightbbox(r), fig), 'a strip outside'
            assert not any(a.overlaps(b) for a in parts(strip, r)
                           for b in parts(ax, r)), 'a strip over its panel'
    axes = list(full)
    for i, a in enumerate(axes):
        for b in axes[i + 1:]:
            assert not full[a].overlaps(full[b]), \
                ('panels overlap', a.get_title(loc='left'),
                 b.get_title(loc='left'))
    edges = list(full.values())
    if fig.legends:
        leg = fig.legends[0].get_window_extent(r)
        assert inside(leg, fig), (leg, fig.bbox)
        for ax, box in full.items():
            assert not leg.overlaps(box), \
                ('the legend covers a panel', ax.get_title(loc='left'))
        edges.append(leg)
    sup = [t for t in fig.texts if t.get_text()]
    for t in sup:
        box = t.get_window_extent(r)
        assert inside(box, fig)
        assert all(box.y0 > b.y1 for b in full.values()), \
            'the figure title over a panel'
        edges.append(box)
    # no room wasted: the outermost texts near the edges; the rows as
    # close as the closest two (one spacing for all rows)
    u = matplotlib.transforms.Bbox.union(edges)
    room = slack * fig.dpi
    assert u.x0 <= room and u.y0 <= room
    assert u.x1 >= fig.bbox.x1 - room and u.y1 >= fig.bbox.y1 - room
    gaps = [full[a].y0 - full[b].y1 for a in axes for b in axes
            if b.get_subplotspec().colspan.start
            == a.get_subplotspec().colspan.start
            and b.get_subplotspec().rowspan.start
            == a.get_subplotspec().rowspan.start + 1]
    assert all(g > 0 for g in gaps)
    if gaps:
        assert min(gaps) <= room, gaps


def window_spans(ax):
    """(x0, x1) of the shaded spans of an axes."""
    out = []
    for p in ax.patches:
        bb = p.get_bbox()
        out.append((bb.x0, bb.x1))
    return out


def line(ax, label):
    hits = [ln for ln in ax.lines if ln.get_label() == label]
    assert len(hits) == 1, (label, [ln.get_label() for ln in ax.lines])
    return hits[0]


RUN_PLOTS = {
    'tracking': (plotting.plot_tracking, 'q', 'rad'),
    'errors': (plotting.plot_errors, 'e', 'rad'),
    'torques': (plotting.plot_torques, 'tau', 'N m'),
}


def check_run_figure(kind, runs, n, window=None, window_label=None):
    """A run figure of ``runs`` ({label: response}): one panel per joint,
    labels, the legend's texts, each run's line equal to its output, the
    window shaded in every panel."""
    fn, base, unit = RUN_PLOTS[kind]
    kw = {} if window is None else {'window': window,
                                    'window_label': window_label}
    fig = fn(runs, **kw)
    assert len(fig.axes) == n
    assert [ax.get_ylabel() for ax in fig.axes] == [
        f'{base}{i + 1} ({unit})' for i in range(n)]
    assert all(ax.get_xlabel() == 'time (s)' for ax in fig.axes)
    want = list(runs) + (['desired'] if kind == 'tracking' else []) + (
        [window_label] if window is not None else [])
    texts = legend_texts(fig)
    assert sorted(texts) == sorted(want) and len(texts) == len(want)
    first = next(iter(runs.values()))
    for i, ax in enumerate(fig.axes):
        for label, resp in runs.items():
            ln = line(ax, label)
            assert np.array_equal(ln.get_xdata(), resp.time)
            assert np.array_equal(ln.get_ydata(), sig(resp, f'{base}[{i}]'))
        if kind == 'tracking':
            assert np.array_equal(line(ax, 'desired').get_ydata(),
                                  sig(first, f'qd[{i}]'))
        if window is not None:
            assert window_spans(ax) == [window]
        else:
            assert window_spans(ax) == []
        assert ax.get_xlim() == (first.time[0], first.time[-1])
    check_style(fig)
    return fig


# ------------------------------------------------------------ run figures

@pytest.mark.parametrize('kind', sorted(RUN_PLOTS))
def test_run_figures_of_a_scenario_with_its_window(kind, scenario3):
    runs, _ = scenario3
    check_run_figure(kind, runs, 2, WINDOW, WINDOW_LABEL)
    # the default window label
    fig = RUN_PLOTS[kind][0](runs, window=WINDOW)
    assert 'event window' in legend_texts(fig)


@pytest.mark.parametrize('kind', sorted(RUN_PLOTS))
def test_run_figures_of_one_response_a_list_and_a_dict(kind, scenario3):
    runs, _ = scenario3
    resp = runs['NFN']
    fig = RUN_PLOTS[kind][0](resp)              # labelled by its sysname
    assert legend_texts(fig) == (['desired'] if kind == 'tracking'
                                 else []) + [resp.sysname]
    fig = RUN_PLOTS[kind][0]([resp, runs['CT-PD']], joints=[1])
    assert len(fig.axes) == 1
    assert fig.axes[0].get_ylabel().startswith(f'{RUN_PLOTS[kind][1]}2 ')
    assert set(legend_texts(fig)) >= {resp.sysname, runs['CT-PD'].sysname}


@pytest.mark.parametrize('kind', ['errors', 'torques'])
def test_run_figures_of_the_readme_loop(kind, readme):
    resp = readme[0]
    check_run_figure(kind, {'NFN (README loop)': resp}, 2)


def test_tracking_needs_q_and_says_what_the_run_has(readme):
    with pytest.raises(ValueError, match=r"no output 'q\[0\]'.*e\[0\]"):
        plotting.plot_tracking(readme[0])


@pytest.mark.parametrize('kind', sorted(RUN_PLOTS))
def test_run_figures_of_a_three_link_loop(kind, three_link):
    runs, loop = three_link
    n = sum(1 for s in loop.output_labels if s.startswith('q['))
    assert n == 3
    check_run_figure(kind, runs, n, WINDOW, 'event')


def test_runs_of_different_joint_counts_are_refused(scenario3, three_link):
    with pytest.raises(ValueError, match='different numbers of joints'):
        plotting.plot_errors({'2': scenario3[0]['NFN'],
                              '3': three_link[0]['NFN']})


# ------------------------------------------------- the full-scale strips

def fitted(runs, i):
    """The zoomed y-limit of joint i (t >= min(1 s, T/2), plus 15 %), and
    the data range."""
    lim = max(np.abs(sig(r, f'e[{i}]')[r.time >= min(1.0, r.time[-1] / 2)])
              .max() for r in runs)
    lo = min(sig(r, f'e[{i}]').min() for r in runs)
    hi = max(sig(r, f'e[{i}]').max() for r in runs)
    return 1.15 * lim + 1e-6, lo, hi


def test_full_scale_strip_appears_exactly_when_the_transient_is_clipped(
        scenario1):
    rest, _, onref = scenario1
    for runs in ({'from rest': rest}, {'from rest': rest, 'on ref': onref},
                 {'on reference': onref}):
        clipped = False
        for i in range(2):
            lim, lo, hi = fitted(runs.values(), i)
            clipped |= lo < -lim or hi > lim
        fig = plotting.plot_errors(runs)
        assert clipped == ('from rest' in runs)   # e2(0) = 1 rad from rest
        for i, ax in enumerate(fig.axes):
            lim, lo, hi = fitted(runs.values(), i)
            assert np.allclose(ax.get_ylim(), (-lim, lim))
            if not clipped:
                assert ax.child_axes == []
                assert 'clipped' not in ax.get_title(loc='left')
                continue
            (strip,) = ax.child_axes
            assert strip.get_title().startswith('full scale')
            y0, y1 = strip.get_ylim()
            assert y0 <= lo and y1 >= hi            # the whole run
            assert strip.get_xlim() == ax.get_xlim()
            assert len(strip.lines) == len(runs)
            for ln, r in zip(strip.lines, runs.values()):
                assert np.array_equal(ln.get_ydata(), sig(r, f'e[{i}]'))
            if lo < -lim or hi > lim:
                assert 'clipped' in ax.get_title(loc='left')
        if clipped:
            check_style(fig)


def test_full_scale_strip_follows_inset_and_ylim(scenario1):
    rest = scenario1[0]
    lo = min(sig(rest, f'e[{i}]').min() for i in range(2))
    hi = max(sig(rest, f'e[{i}]').max() for i in range(2))
    # explicit limits that clip: no strip unless asked for
    fig = plotting.plot_errors(rest, ylim=(-0.01, 0.01))
    assert all(ax.child_axes == [] for ax in fig.axes)
    assert all(ax.get_ylim() == (-0.01, 0.01) for ax in fig.axes)
    fig = plotting.plot_errors(rest, ylim=(-0.01, 0.01), inset=True)
    assert all(len(ax.child_axes) == 1 for ax in fig.axes)
    # limits covering everything, strips forced
    fig = plotting.plot_errors(rest, ylim=(lo - 1, hi + 1), inset=True)
    assert all(len(ax.child_axes) == 1 for ax in fig.axes)
    assert all('clipped' not in ax.get_title(loc='left') for ax in fig.axes)
    # no strip, but the clipping is still said
    fig = plotting.plot_errors(rest, inset=False)
    assert all(ax.child_axes == [] for ax in fig.axes)
    assert 'clipped: data' in fig.axes[1].get_title(loc='left')


def test_torques_zoom_past_the_start_up_peak(scenario1):
    """plot_torques: limits from the data at t >= T/2 (its range plus 15 %
    each side), full-scale strips exactly when that clips."""
    rest, _, onref = scenario1
    for runs in ({'from rest': rest}, {'on reference': onref}):
        fig = plotting.plot_torques(runs)
        clipped, spans = False, []
        for i in range(2):
            late = [sig(r, f'tau[{i}]')[r.time >= r.time[-1] / 2]
                    for r in runs.values()]
            a = min(x.min() for x in late)
            b = max(x.max() for x in late)
            lo = min(sig(r, f'tau[{i}]').min() for r in runs.values())
            hi = max(sig(r, f'tau[{i}]').max() for r in runs.values())
            zoom = (a - 0.15 * (b - a), b + 0.15 * (b - a))
            clipped |= lo < zoom[0] or hi > zoom[1]
            spans.append((zoom, lo, hi))
        for ax, (zoom, lo, hi) in zip(fig.axes, spans):
            assert np.allclose(ax.get_ylim(), zoom)
            assert len(ax.child_axes) == int(clipped)
            if clipped:
                y0, y1 = ax.child_axes[0].get_ylim()
                assert y0 <= lo and y1 >= hi
        assert clipped == ('from rest' in runs)   # Kv r(0) from rest
    fig = plotting.plot_torques(rest, ylim=(-500, 500))
    assert all(ax.child_axes == [] and ax.get_ylim() == (-500, 500)
               for ax in fig.axes)


# ----------------------------------------------------------- weight norms

def independent_projections(resp, prefix, Xf):
    """|Xf_i . W_il| from the response's states, with numpy: (K, n, L)."""
    Xf = np.asarray(Xf, dtype=float)
    n, m = Xf.shape
    labels = [s for s in resp.state_labels if s.startswith(prefix + 'W[')]
    L = len(labels) // (n * m)
    W = np.array([[[resp.states[resp.state_labels.index(
        f'{prefix}W[{i},{l},{k}]')] for k in range(m)] for l in range(L)]
        for i in range(n)])                             # (n, L, m, K)
    P = np.abs(np.einsum('ilkt,ik->til', W, Xf))
    norms = np.sqrt((W ** 2).sum(axis=(1, 2))).T        # (K, n)
    return P, norms


def check_weight_norms(fig, resp, prefix, Xf, bound):
    P, norms = independent_projections(resp, prefix, Xf)
    n, L = P.shape[1:]
    assert len(fig.axes) == 2 * n
    assert {ax.get_subplotspec().get_geometry()[:2] for ax in fig.axes} == \
        {(n, 2)}
    for ax in fig.axes:
        assert ax.get_xlabel() == 'time (s)' and ax.get_ylabel()
    for i in range(n):
        left, right = fig.axes[2 * i], fig.axes[2 * i + 1]
        for l in range(L):
            ln = line(left, f'term l = {l + 1}')
            assert np.allclose(ln.get_ydata(), P[:, i, l], rtol=1e-12,
                               atol=1e-9)
        bl = [ln for ln in left.lines if 'bound' in ln.get_label()]
        if bound is None:
            assert bl == []
        else:
            assert len(bl) == 1 and bl[0].get_linestyle() == '--'
            assert np.all(np.asarray(bl[0].get_ydata()) == bound[i])
        assert np.allclose(line(right, '||W_i|| (Frobenius)').get_ydata(),
                           norms[:, i], rtol=1e-12, atol=1e-12)
    texts = legend_texts(fig)
    assert [t for t in texts if t.startswith('term')] == [
        f'term l = {l + 1}' for l in range(L)]
    assert ('hopping bound M_fi (eq. 31)' in texts) == (bound is not None)
    check_style(fig)
    return P


def test_weight_norms_of_a_scenario_nfn(scenario1):
    rest, scen, _ = scenario1
    centres = sc.SETTINGS['nfn']['centres']
    M = [sc.SETTINGS['nfn']['bound']] * 2
    fig = plotting.plot_weight_norms(rest, 'nfn', system=scen.system,
                                     window=WINDOW)
    check_weight_norms(fig, rest, 'nfn_', centres, M)
    assert 'event window' in legend_texts(fig)
    # the block itself, without the loop: the same lines
    est = [s for s in scen.system.syslist if s.name == 'nfn'][0]
    fig2 = plotting.plot_weight_norms(rest, est)
    for a, b in zip(fig.axes, fig2.axes):
        assert all(np.array_equal(x.get_ydata(), y.get_ydata())
                   for x, y in zip(a.lines, b.lines))
    # params override the block's (here: a bound line at another value)
    fig3 = plotting.plot_weight_norms(rest, est, params={'bound': 1500.0})
    check_weight_norms(fig3, rest, 'nfn_', centres, [1500.0] * 2)


def test_weight_norms_of_the_readme_and_three_link_loops(readme,
                                                         three_link):
    resp, loop, nfn = readme
    for est, system in ((nfn, None), ('nfn', loop), (nfn, loop)):
        fig = plotting.plot_weight_norms(resp, est, system=system)
        check_weight_norms(fig, resp, 'nfn_', nfb.blocks.nfn.nfn_model(
            nfn).centres, None)                 # no hopping: no bound
    runs, loop3 = three_link
    fig = plotting.plot_weight_norms(runs['NFN'], 'nfn', system=loop3)
    est = [s for s in loop3.syslist if s.name == 'nfn'][0]
    check_weight_norms(fig, runs['NFN'], 'nfn_',
                       est.param_values()['Xf'], None)


@pytest.mark.filterwarnings('ignore:Unused output')
def test_weight_norms_in_a_nested_loop(readme):
    resp, loop, nfn = readme
    outer = ct.interconnect([loop], inplist=['tau_d[0]', 'tau_d[1]'],
                            outlist=['e[0]', 'e[1]'], name='outer')
    nested = run(outer, 0.05)
    (first,) = [s for s in nested.state_labels if s.endswith('W[0,0,0]')]
    prefix = first[:-len('W[0,0,0]')]
    assert prefix.endswith('_nfn_') and prefix != 'nfn_'   # <loop>_nfn_W
    fig = plotting.plot_weight_norms(nested, 'nfn', system=outer)
    check_weight_norms(fig, nested, prefix,
                       nfb.blocks.nfn.nfn_model(nfn).centres, None)
    with pytest.raises(ValueError, match='pass system='):
        plotting.plot_weight_norms(nested, nfn)


def test_hopping_keeps_the_projections_below_the_bound(scenario1):
    """Eq. (31): with M_fi = 1000 (the report's '1-hopping' run) the
    projections, which exceed 1000 under the default bound within the
    same time, stay at or below it.  Looser tolerances than the defaults:
    the solution slides along |p_il| = M_fi, where an adaptive solver at
    tight tolerances chatters (see nfn_estimator)."""
    rest = scenario1[0]
    centres = sc.SETTINGS['nfn']['centres']
    Tb, tol = 0.3, dict(rtol=1e-5, atol=1e-7)
    free, _ = independent_projections(rest, 'nfn_', centres)
    assert free[rest.time <= Tb].max() > 1000.0        # the bound would act
    s = sc.build(1, 'nfn', T=Tb, bound=1000.0)
    resp = s.simulate(backend='scheduled', **tol)
    fig = plotting.plot_weight_norms(resp, 'nfn', system=s.system)
    P = check_weight_norms(fig, resp, 'nfn_', centres, [1000.0] * 2)
    assert P.max() <= 1000.0 * (1 + 1e-3)
    assert P.max() >= 1000.0 * (1 - 1e-3)             # reached: hopping acted
    # the same run, the bound given as a run-time param: the figure takes
    # the bound from the response's params
    s2 = sc.build(1, 'nfn', T=Tb)
    resp2 = s2.simulate(backend='scheduled', params={'bound': [1000.0] * 2},
                        **tol)
    fig2 = plotting.plot_weight_norms(resp2, 'nfn', system=s2.system)
    P2 = check_weight_norms(fig2, resp2, 'nfn_', centres, [1000.0] * 2)
    assert np.allclose(P2, P, rtol=1e-9, atol=1e-6)


def test_weight_norms_of_the_one_layer_nn():
    s = sc.build(1, 'nn', T=T)
    resp = s.simulate(backend='scheduled')
    fig = plotting.plot_weight_norms(resp, 'nn', system=s.system,
                                     window=WINDOW, window_label='w')
    (ax,) = fig.axes
    W = np.array([resp.states[resp.state_labels.index(f'nn_W[{l},{i}]')]
                  for l in range(10) for i in range(2)])
    assert np.allclose(line(ax, '||W|| (Frobenius)').get_ydata(),
                       np.sqrt((W ** 2).sum(axis=0)))
    W = W.reshape(10, 2, -1)
    for i in range(2):
        assert np.allclose(line(ax, f'||W[:, {i + 1}]|| (joint {i + 1})')
                           .get_ydata(), np.sqrt((W[:, i] ** 2).sum(axis=0)))
    assert not any('bound' in ln.get_label() for ln in ax.lines)
    assert ax.get_xlabel() and ax.get_ylabel()
    assert 'w' in legend_texts(fig)
    check_style(fig)


def test_raw_weights_still_plot(readme, scenario1):
    resp, _, _ = readme
    fig = plotting.plot_weights(resp)
    assert len(fig.axes[0].lines) == 100          # the NFN's 100 weights
    names = nfb.blocks.nfn.nfn_model(readme[2]).state_names
    for name, ln in zip(names, fig.axes[0].lines):
        assert np.array_equal(ln.get_ydata(), resp.states[
            resp.state_labels.index('nfn_' + name)])
    fig = plotting.plot_weights(resp, max_lines=7)
    assert len(fig.axes[0].lines) == 7
    assert '7 of the 100' in fig.axes[0].get_title(loc='left')


# ------------------------------------------------------------- Lyapunov

def test_plot_lyapunov_is_the_analysis_function_in_the_module_style(
        scenario1):
    rest, scen, _ = scenario1
    assert plotting.plot_lyapunov is nfb.analysis.plot_lyapunov
    mon = nfb.lyapunov_monitor(scen.system, rest)
    fig = plotting.plot_lyapunov(mon)
    assert len(fig.axes) == 2
    assert all(ax.get_xlabel() == 'time (s)' and ax.get_ylabel()
               for ax in fig.axes)
    texts = legend_texts(fig)
    assert texts[0] == 'V' and any('Theorem 2' in t for t in texts)
    check_style(fig)
    # on the caller's axes: a legend beside each of them
    f, axes = plt.subplots(2, 1)
    assert plotting.plot_lyapunov(mon, axes=axes) is f
    assert all(ax.get_legend() is not None for ax in axes)


# ---------------------------------------------------------------- layout

@pytest.fixture(scope='module')
def six_joints():
    """Two hand-made runs of six joints (outputs q, qd, e, tau): a start-up
    transient in every error and torque (the zoom clips it), joints of
    magnitudes 1e-4 to 10 (angles, errors) and 1e-3 to 1e7 (torques: tick
    labels of every width, an offset text), and a run whose label is
    long enough to be wrapped in the legend."""
    t = np.linspace(0.0, 2.0, 201)
    runs = {}
    for k, label in enumerate(('hand-made', 'a hand-made run whose label is '
                                            'long enough to be wrapped')):
        outs, labels = [], []
        for base in ('q', 'qd', 'e', 'tau'):
            for i in range(6):
                scale = 10.0 ** (2 * i - 3 if base == 'tau' else i - 4)
                wave = np.sin(2 * t + i + k)
                if base in ('e', 'tau'):
                    wave = 0.1 * wave + 3.0 * np.exp(-10 * t)
                outs.append(scale * wave)
                labels.append(f'{base}[{i}]')
        runs[label] = ct.TimeResponseData(t, np.array(outs),
                                          output_labels=labels,
                                          issiso=False, sysname=label)
    return runs


def runs_of(n, request):
    """``({label: response}, joints)``: runs of ``n`` = 1, 2, 3 or 6
    joints from this module's fixtures (1: joint 2 of scenario 3)."""
    if n in (1, 2):
        return request.getfixturevalue('scenario3')[0], \
            [1] if n == 1 else None
    if n == 3:
        return request.getfixturevalue('three_link')[0], None
    return request.getfixturevalue('six_joints'), None


@pytest.mark.parametrize('n', [1, 2, 3, 6])
@pytest.mark.parametrize('kind, inset', [
    ('tracking', None), ('errors', True), ('errors', False),
    ('torques', True), ('torques', False)])
def test_layout_of_the_run_figures(kind, inset, n, request):
    """Every text inside the figure, no panel over another, the legend
    (the runs, the window) clear of every panel and strip, for 1 to 6
    joints, with and without the full-scale strips."""
    runs, joints = runs_of(n, request)
    kw = {} if inset is None else {'inset': inset}
    fig = RUN_PLOTS[kind][0](runs, joints=joints, window=WINDOW,
                             window_label=WINDOW_LABEL, **kw)
    assert len(fig.axes) == n
    assert [len(ax.child_axes) for ax in fig.axes] == [int(bool(inset))] * n
    assert fig.get_layout_engine() is None
    assert fig.get_figheight() == pytest.approx(
        plotting.STYLE['panel_height'] * n + 0.7)
    assert len(legend_texts(fig)) == len(runs) + 1 + (kind == 'tracking')
    check_layout(fig)
    if inset:           # the strips in their own column, beyond the panels
        r = fig.canvas.get_renderer()
        right = max(ax.get_tightbbox(r, bbox_extra_artists=[]).x1
                    for ax in fig.axes)
        assert all(s.get_window_extent().x0 > right
                   for ax in fig.axes for s in ax.child_axes)


def test_the_layout_follows_the_texts(six_joints, scenario3):
    """Wider tick labels and a wider legend take their room from the
    panels: the six-joint torques (labels up to 1e7, a wrapped run label)
    leave narrower panels than scenario 3's."""
    narrow = plotting.plot_torques(scenario3[0], inset=False)
    wide = plotting.plot_torques(six_joints, inset=False)
    w = [f.axes[0].get_position().width for f in (narrow, wide)]
    assert w[1] < w[0]
    for fig in (narrow, wide):
        check_layout(fig)
    # the legend's column: as wide as the legend, at the right edge
    r = wide.canvas.get_renderer()
    leg = wide.legends[0].get_window_extent(r)
    assert leg.x1 == pytest.approx(wide.bbox.x1, abs=0.1 * wide.dpi)
    assert max(ax.get_tightbbox(r).x1 for ax in wide.axes) < leg.x0


def test_layout_of_the_weight_and_lyapunov_figures(scenario1, three_link):
    """Without a legend (the raw weights), two columns of panels (the
    weight norms of 2 and 3 joints), log axes and math text (Lyapunov)."""
    rest, scen, _ = scenario1
    figs = [plotting.plot_weights(rest),
            plotting.plot_weight_norms(rest, 'nfn', system=scen.system,
                                       window=WINDOW),
            plotting.plot_weight_norms(three_link[0]['NFN'], 'nfn',
                                       system=three_link[1]),
            plotting.plot_lyapunov(nfb.lyapunov_monitor(scen.system, rest))]
    assert figs[0].legends == []
    assert [len(f.axes) for f in figs] == [1, 4, 6, 2]
    for fig in figs:
        assert fig.get_layout_engine() is None
        check_layout(fig)


def test_a_figure_is_drawn_once_per_save(scenario1, monkeypatch):
    """No layout engine, whatever rcParams ask for: saving draws the
    figure once (a layout engine draws it once more, to measure it)."""
    from matplotlib.figure import Figure
    draws, real = [], Figure.draw

    def counted(self, renderer):
        draws.append(self)
        return real(self, renderer)

    monkeypatch.setattr(Figure, 'draw', counted)
    with matplotlib.rc_context({'figure.constrained_layout.use': True}):
        fig = plotting.plot_errors(scenario1[0], title='from rest')
    assert fig.get_layout_engine() is None
    assert [len(ax.child_axes) for ax in fig.axes] == [1, 1]
    fig.savefig(io.BytesIO(), format='png', dpi=50)
    assert draws == [fig]
    check_layout(fig)


# ------------------------------------------------------------- bad input

@pytest.mark.parametrize('fn', [plotting.plot_tracking, plotting.plot_errors,
                                plotting.plot_torques])
def test_bad_responses_are_refused(fn, scenario3):
    resp = scenario3[0]['NFN']
    with pytest.raises(TypeError, match='TimeResponseData.*str'):
        fn('resp')
    with pytest.raises(ValueError, match='empty'):
        fn({})
    with pytest.raises(ValueError, match='empty'):
        fn([])
    with pytest.raises(TypeError, match="'b' is a int"):
        fn({'a': resp, 'b': 3})
    with pytest.raises(TypeError, match='TimeResponseData'):
        fn(None)
    bare = ct.TimeResponseData([0.0, 1.0], [[1.0, 2.0]],
                               output_labels=['y[0]'], issiso=False)
    with pytest.raises(ValueError, match=r"q\[i\], e\[i\] or tau\[i\].*y\[0\]"):
        fn(bare)
    with pytest.raises(ValueError, match='joints'):
        fn(resp, joints=[2])
    with pytest.raises(ValueError, match='joints'):
        fn(resp, joints=[])
    for w in ((1.0,), (0.4, 0.2), 'ab', (0.0, np.inf)):
        with pytest.raises(ValueError, match='window'):
            fn(resp, window=w)
    with pytest.raises(ValueError, match='window_label needs a window'):
        fn(resp, window_label='x')


def test_bad_error_and_torque_arguments(scenario3):
    resp = scenario3[0]['NFN']
    for bad in ('yes', 1, None):
        with pytest.raises(ValueError, match='inset'):
            plotting.plot_errors(resp, inset=bad)
    for bad in ((1.0, -1.0), (0.0,), 'ab'):
        with pytest.raises(ValueError, match='ylim'):
            plotting.plot_errors(resp, ylim=bad)
    only_e = ct.TimeResponseData([0.0, 1.0], [[1.0, 2.0]],
                                 output_labels=['e[0]'], issiso=False,
                                 sysname='hand')
    with pytest.raises(ValueError,
                       match=r"run 'hand'.*no output 'tau\[0\]'.*e\[0\]"):
        plotting.plot_torques(only_e)


def test_bad_weight_norm_arguments(scenario1, scenario3):
    rest, scen, _ = scenario1
    with pytest.raises(TypeError, match='TimeResponseData'):
        plotting.plot_weight_norms({'a': rest}, 'nfn', system=scen.system)
    with pytest.raises(ValueError, match='pass system='):
        plotting.plot_weight_norms(rest, 'nfn')
    with pytest.raises(ValueError, match="'nn' is not a block.*plant"):
        plotting.plot_weight_norms(rest, 'nn', system=scen.system)
    with pytest.raises(TypeError, match='neither'):
        plotting.plot_weight_norms(rest, 'plant', system=scen.system)
    ctpd = sc.build(3, 'ctpd', T=T)
    with pytest.raises(TypeError, match='NFN .* or one-layer NN'):
        plotting.plot_weight_norms(scenario3[0]['CT-PD'], 'ctpd',
                                   system=ctpd.system)
    with pytest.raises(TypeError, match='estimator must be'):
        plotting.plot_weight_norms(rest, 3, system=scen.system)
    with pytest.raises(TypeError, match='system must be'):
        plotting.plot_weight_norms(rest, 'nfn', system='loop')
    with pytest.raises(TypeError, match='params must be a dict'):
        plotting.plot_weight_norms(rest, 'nfn', system=scen.system,
                                   params=[1.0])
    other = sc.build(1, 'nn', T=T)
    est = [s for s in scen.system.syslist if s.name == 'nfn'][0]
    with pytest.raises(ValueError, match='not a block of system'):
        plotting.plot_weight_norms(rest, est, system=other.system)
    # the CT-PD run has no NFN states
    with pytest.raises(ValueError, match=r"no states 'nfn_W\[0,0,0\]'"):
        plotting.plot_weight_norms(scenario3[0]['CT-PD'], est)
    with pytest.raises(TypeError, match='TimeResponseData'):
        plotting.plot_weights('resp')
    with pytest.raises(ValueError, match='max_lines'):
        plotting.plot_weights(rest, max_lines=0)
    with pytest.raises(ValueError, match="no states starting with 'x_'"):
        plotting.plot_weights(rest, prefix='x_')


# ------------------------------------------------- import and re-exports

IMPORT_CHECK = r'''
import builtins, sys
importers = []
real = builtins.__import__
def spy(name, globals=None, locals=None, fromlist=(), level=0):
    if level == 0 and name.split('.')[0] == 'matplotlib':
        importers.append((globals or {}).get('__name__'))
    return real(name, globals, locals, fromlist, level)
builtins.__import__ = spy
import control
print('matplotlib.pyplot' in sys.modules)
import nfblocks as nfb
builtins.__import__ = real
print(sorted({m for m in importers if m and m.startswith('nfblocks')}))
print('matplotlib.pyplot' in sys.modules)
print(callable(nfb.plotting.plot_errors), callable(nfb.plotting.plot_torques))
from nfblocks.plotting import *
print(sorted(k for k in dir() if k.startswith('plot_')))
'''


def test_import_is_lazy_and_plotting_is_an_attribute():
    """``import nfblocks`` gives ``nfb.plotting``, and no nfblocks module
    imports matplotlib at import time.  (python-control 0.10 itself imports
    matplotlib.pyplot, so ``'matplotlib.pyplot' not in sys.modules`` after
    ``import nfblocks`` is asserted only where python-control does not.)"""
    out = subprocess.run([sys.executable, '-c', IMPORT_CHECK],
                         capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, MPLBACKEND='Agg'))
    assert out.returncode == 0, out.stderr
    by_control, importers, after, attrs, star = \
        out.stdout.strip().splitlines()
    assert importers == '[]', f'nfblocks modules importing matplotlib: ' \
        f'{importers}'
    if by_control == 'False':
        assert after == 'False'
    assert attrs == 'True True'
    assert star == str(sorted(n for n in plotting.__all__
                              if n.startswith('plot_')))


def test_the_arm_drawings_are_plotting_functions():
    from nfblocks import _animation
    assert {'animate_arm', 'plot_arm'} <= set(plotting.__all__)
    assert plotting.animate_arm is _animation.animate_arm
    assert plotting.plot_arm is _animation.plot_arm


# ----------------------------------------------- the paper's figure writer

def test_paper_figure_writer_uses_these_plots(tmp_path, scenario1,
                                              scenario3):
    """report.write_figures draws figs 3-9 with plot_tracking and
    plot_errors, and the torque and weight figures beside them with
    plot_torques and plot_weight_norms (runs of 0.5 s standing in for every
    run; the event windows of scenarios 3 and 4 lie beyond them)."""
    from nfblocks.paper import report
    resp = {1: scenario1[0], 2: scenario3[0]['NFN'], 3: scenario3[0]['NFN'],
            4: scenario3[0]['CT-PD']}
    scen = {1: scenario1[1], 2: scenario3[1], 3: scenario3[1],
            4: scenario3[1]}
    results = {k: {c: {'response': resp[k], 'scenario': scen[k]}
                   for c in sc.CONTROLLERS[k]} for k in resp}
    paths = report.write_figures(results, str(tmp_path))
    assert sorted(p.rsplit('/', 1)[-1] for p in paths) == sorted(
        f'{name}.png' for name in report._FIGS)
    for p in paths:
        with open(p, 'rb') as f:
            assert f.read(8) == b'\x89PNG\r\n\x1a\n'


def test_a_run_that_ends_before_its_event_has_no_window():
    """scenarios.build cuts the event window at the horizon; a run over
    before the event starts has none (instead of an inverted (5, 0.5))."""
    assert sc.build(3, 'nfn', T=0.5).window is None
    assert sc.build(3, 'nfn', T=12).window == (5.0, 12.0)
    assert sc.build(4, 'ctpd', T=15).window == (10.0, 15.0)
