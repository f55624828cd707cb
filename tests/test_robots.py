"""nfn_centres, and the NFN / NN / CT-PD comparison on URDF robots
(``examples/robots_nfn.py``).

Checked: on a two-link arm the centres span exactly the inverse-dynamics
torque range along a sinusoid (computed here from the closed-form two-link
dynamics at the sinusoid's analytic derivatives) widened by the documented
margin, evenly; bad arguments give clear errors.  On the UR5 and the Panda
(Pinocchio and example-robot-data; skipped without them) the example's
references stay inside the joint limits, and the UR5 comparison runs on the
compiled backend at a short horizon with finite MSE for every controller.
"""

import importlib.util
import math
import pathlib

import numpy as np
import pytest

import nfblocks as nfb
from nfblocks.blocks.design import nfn_centres

ROOT = pathlib.Path(__file__).resolve().parents[1]

# example-robot-data 4.3's loader uses an attribute Pinocchio deprecates
pytestmark = pytest.mark.filterwarnings(
    'ignore::DeprecationWarning:example_robot_data')

M1, M2, A1, A2, G = 1.3, 0.7, 0.9, 0.6, 9.8
AMP, OMEGA = np.array([0.8, 0.5]), np.array([1.0, 2.0])
PHASE, OFFSET = np.array([0.3, 1.2]), np.array([0.4, -0.6])


def two_link_torque(t):
    """``M(qd) ddqd + Vm(qd, dqd) dqd + G(qd)`` of the two-link arm at the
    sinusoid's analytic qd, dqd, ddqd, vectorized over ``t``: (len(t), 2).
    Written out from the closed form (not through nfblocks' kernels)."""
    t = np.asarray(t, dtype=float)[:, None]
    ph = OMEGA * t + PHASE
    q = AMP * np.sin(ph) + OFFSET
    dq = AMP * OMEGA * np.cos(ph)
    ddq = -AMP * OMEGA ** 2 * np.sin(ph)
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    c1, c12 = np.cos(q[:, 0]), np.cos(q[:, 0] + q[:, 1])
    m11 = (M1 + M2) * A1 ** 2 + M2 * A2 ** 2 + 2 * M2 * A1 * A2 * c2
    m12 = M2 * A2 ** 2 + M2 * A1 * A2 * c2
    m22 = M2 * A2 ** 2
    h = M2 * A1 * A2 * s2
    tau1 = (m11 * ddq[:, 0] + m12 * ddq[:, 1]
            - h * (2 * dq[:, 0] * dq[:, 1] + dq[:, 1] ** 2)
            + (M1 + M2) * G * A1 * c1 + M2 * G * A2 * c12)
    tau2 = (m12 * ddq[:, 0] + m22 * ddq[:, 1] + h * dq[:, 0] ** 2
            + M2 * G * A2 * c12)
    return np.column_stack([tau1, tau2])


@pytest.fixture
def arm():
    return nfb.TwoLinkArm(M1, M2, A1, A2, G)


@pytest.fixture
def ref():
    return nfb.sinusoid_reference(AMP, OMEGA, PHASE, OFFSET)


def test_closed_form_is_the_arm(arm):
    """The test's own two-link torque agrees with the model's."""
    ts = np.linspace(0.0, 3.0, 7)
    ph = OMEGA * ts[:, None] + PHASE
    want = [arm.inverse_dynamics(AMP * np.sin(p) + OFFSET,
                                 AMP * OMEGA * np.cos(p),
                                 -AMP * OMEGA ** 2 * np.sin(p)) for p in ph]
    np.testing.assert_allclose(two_link_torque(ts), want, rtol=1e-13,
                               atol=1e-12)


@pytest.mark.parametrize('T, m, margin, min_margin', [
    (2 * np.pi, 5, 0.1, 1.0),          # the defaults
    (4.0, 3, 0.25, 0.5),
    (7.5, 8, [0.0, 0.3], [2.0, 0.0]),  # per joint
])
def test_centres_span_the_torque_range(arm, ref, T, m, margin, min_margin):
    dt = 0.01
    Xf = nfn_centres(arm, ref, T, m, margin=margin, min_margin=min_margin,
                     dt=dt)
    assert Xf.shape == (2, m) and Xf.dtype == float
    # the same grid as the function's: 0, dt, ..., T
    k = int(round(T / dt))
    grid = np.linspace(0.0, T, k + 1) if abs(k * dt - T) < 1e-12 else \
        np.r_[np.arange(0.0, T, dt), T]
    tau = two_link_torque(grid)
    lo, hi = tau.min(axis=0), tau.max(axis=0)
    pad = np.maximum(np.asarray(margin) * (hi - lo), min_margin)
    np.testing.assert_allclose(Xf[:, 0], lo - pad, rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(Xf[:, -1], hi + pad, rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(np.diff(Xf, axis=1),
                               ((hi - lo + 2 * pad) / (m - 1))[:, None]
                               * np.ones((1, m - 1)), rtol=1e-10)
    # a dense grid gives the same range to the grid's resolution
    dense = two_link_torque(np.linspace(0.0, T, 200_001))
    dlo, dhi = dense.min(axis=0), dense.max(axis=0)
    assert np.all(np.abs(lo - dlo) < 1e-3 * (dhi - dlo))
    assert np.all(np.abs(hi - dhi) < 1e-3 * (dhi - dlo))
    # it is what the NFN takes
    est = nfb.nfn_estimator(Xf, 1.5, modification=None)
    np.testing.assert_array_equal(est.param_specs['Xf'].default, Xf)


def test_centres_default_margin_and_grid(arm, ref):
    """Defaults: 5 centres, 10 % of the range on each side but at least
    1 N m, the 0.01 s grid."""
    T = 3.0
    Xf = nfn_centres(arm, ref, T)
    tau = two_link_torque(np.linspace(0.0, T, 301))
    lo, hi = tau.min(axis=0), tau.max(axis=0)
    pad = np.maximum(0.1 * (hi - lo), 1.0)
    np.testing.assert_allclose(Xf, np.linspace(lo - pad, hi + pad, 5).T,
                               rtol=1e-12, atol=1e-11)


def test_centres_of_a_constant_torque_are_kept_apart():
    """At rest without gravity the torque is zero: the least margin spreads
    the centres over [-min_margin, min_margin]."""
    arm = nfb.TwoLinkArm(g=0.0)
    still = nfb.sinusoid_reference(0.0, 1.0, 0.0, 0.2, n=2)
    np.testing.assert_allclose(nfn_centres(arm, still, 1.0, 3),
                               [[-1.0, 0.0, 1.0]] * 2, atol=1e-15)
    with pytest.raises(ValueError, match='positive min_margin'):
        nfn_centres(arm, still, 1.0, 3, min_margin=0.0)


def test_centres_grid_holds_T_and_the_breakpoints(arm):
    """The torque is evaluated at T and at the reference's breakpoints,
    also off the dt grid: here q1 = -|t - 0.25| (dq2 = ddq = 0), so tau1 =
    G1(q1) peaks at the breakpoint t = 0.25 and is least at T = 0.555."""
    ref = nfb.function_reference(
        lambda t: ([-abs(t - 0.25), 0.0], [-np.sign(t - 0.25), 0.0],
                   [0.0, 0.0]), 2, breakpoints=[0.25])
    Xf = nfn_centres(arm, ref, 0.555, 3, dt=0.1, margin=0.0, min_margin=0.5)
    top = arm.gravity(np.zeros(2))[0]
    end = arm.gravity(np.array([-0.305, 0.0]))[0]
    assert Xf[0, -1] == pytest.approx(top + 0.5, rel=1e-14)
    assert Xf[0, 0] == pytest.approx(end - 0.5, rel=1e-14)


def test_centres_bad_inputs(arm, ref):
    for m in (1, 0, -3):
        with pytest.raises(ValueError, match=r'm must be an integer >= 2 '
                                             r'\(one centre cannot span'):
            nfn_centres(arm, ref, 1.0, m)
    for m in (2.5, True, '5'):            # not an integer: a TypeError
        with pytest.raises(TypeError, match='m must be an integer'):
            nfn_centres(arm, ref, 1.0, m)
    for T in (0.0, -1.0):
        with pytest.raises(ValueError, match=f'T must be > 0, got {T}'):
            nfn_centres(arm, ref, T)
    for T in (math.nan, math.inf):
        with pytest.raises(ValueError, match=f'T must be finite, got {T}'):
            nfn_centres(arm, ref, T)
    with pytest.raises(TypeError, match='T must be a real number'):
        nfn_centres(arm, ref, '1')
    with pytest.raises(ValueError, match='dt must be > 0, got 0.0'):
        nfn_centres(arm, ref, 1.0, dt=0.0)
    with pytest.raises(ValueError, match='margin must be >= 0, got -0.1'):
        nfn_centres(arm, ref, 1.0, margin=-0.1)
    with pytest.raises(ValueError, match=r'min_margin must be a number or 2'):
        nfn_centres(arm, ref, 1.0, min_margin=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r'3 n = 6 outputs .* got 9'):
        nfn_centres(arm, nfb.sinusoid_reference(n=3), 1.0)
    with pytest.raises(ValueError, match='without inputs or states'):
        nfn_centres(arm, nfb.ctpd_controller(arm), 1.0)
    with pytest.raises(TypeError, match='control.InputOutputSystem'):
        nfn_centres(arm, lambda t: t, 1.0)
    with pytest.raises(TypeError, match='Manipulator protocol'):
        nfn_centres(object(), ref, 1.0)
    bad = nfb.function_reference(
        lambda t: (np.full(2, np.nan), np.zeros(2), np.zeros(2)), 2)
    with pytest.raises(ValueError, match='not finite'):
        nfn_centres(arm, bad, 1.0)


# ---------------------------------------------------------------------------
# the robots
# ---------------------------------------------------------------------------

@pytest.fixture(scope='module')
def example():
    pytest.importorskip('pinocchio')
    erd = pytest.importorskip('example_robot_data')
    if not hasattr(erd, 'load'):         # 4.4 and later ship no loader
        pytest.skip('example_robot_data has no load() (needs < 4.4)')
    path = ROOT / 'examples' / 'robots_nfn.py'
    spec = importlib.util.spec_from_file_location('robots_nfn', path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.missing_dependency() == ''
    return mod


@pytest.mark.parametrize('name, n', [('ur5', 6), ('panda', 7)])
def test_reference_is_inside_the_limits(example, name, n):
    nominal, true = example.load_robot(name)
    assert nominal.n == true.n == n
    ref = example.reference(name, n)
    lim = nominal.position_limits
    assert np.all(np.isfinite(lim))
    # the sinusoid's range is offset +- amplitude (one period is in 10 s)
    c, a = np.asarray(example.POSES[name]), example.AMPLITUDE
    assert np.all(c - a >= lim[:, 0] + example.CLEARANCE)
    assert np.all(c + a <= lim[:, 1] - example.CLEARANCE)
    lo, hi = example.check_limits(nominal, ref, 10.0)
    np.testing.assert_allclose(lo, c - a, atol=1e-5)
    np.testing.assert_allclose(hi, c + a, atol=1e-5)
    # the payload error: only the last link, 20 % heavier in the plant
    kn, kt = nominal.kernel_params(), true.kernel_params()
    np.testing.assert_array_equal(kt['masses'][:-1], kn['masses'][:-1])
    assert kt['masses'][-1] == pytest.approx(1.2 * kn['masses'][-1])
    np.testing.assert_allclose(kt['inertias'][-1], 1.2 * kn['inertias'][-1])
    # a pose outside the limits is refused
    bad = nfb.sinusoid_reference(a, 1.0, 0.0, lim[:, 1], n=n)
    with pytest.raises(ValueError, match='leaves the joint limits'):
        example.check_limits(nominal, bad, 10.0)


def test_ur5_comparison_compiled(example):
    pytest.importorskip('CyRK')
    from nfblocks.engine import compiled
    if not compiled.available():
        pytest.skip('the compiled backend needs numba and CyRK')
    T = 0.6
    result = example.compare('ur5', T, backend='compiled')
    assert result['n'] == 6 and set(result['runs']) == set(
        example.CONDITIONS)
    for cond, runs in result['runs'].items():
        assert list(runs) == list(example.RUNS[cond])
        for label, r in runs.items():
            # CT-PD on the SerialArm compiles too (its inverse dynamics
            # is a kernel of the serial chain)
            assert r['backend'] == 'compiled', (cond, label)
            assert r['response'].time[-1] == pytest.approx(T)
            assert r['mse'].shape == (6,) and np.all(np.isfinite(r['mse']))
            for w in r['mse_window'].values():
                assert w.shape == (6,) and np.all(np.isfinite(w))
    table = example.mse_table(result)
    rows = {}
    for line in table.splitlines():
        parts = line.rsplit(None, 7)
        if len(parts) == 8 and parts[0] in ('NFN', 'NN', 'CT-PD'):
            rows.setdefault(parts[0], []).append([float(v)
                                                  for v in parts[1:]])
    assert {k: len(v) for k, v in rows.items()} == {'NFN': 3, 'NN': 3,
                                                    'CT-PD': 3}
    for vals in rows.values():
        v = np.array(vals)
        assert np.all(np.isfinite(v)) and np.all(v >= 0)
        np.testing.assert_allclose(v[:, -1], v[:, :-1].sum(axis=1),
                                   rtol=2e-2)
    # the disturbances act: CT-PD's error grows with scenario 2's 20 N m
    runs = result['runs']
    assert runs['scenario 2']['CT-PD']['mse'].sum() > \
        10 * runs['none']['CT-PD']['mse'].sum()
    verdicts = example.claims(result)
    assert len(verdicts) == 7
    assert all(isinstance(c['holds'], bool) and c['evidence']
               for c in verdicts)
    text = example.report(result)
    assert 'the paper\'s claims on this robot' in text


def test_example_stops_cleanly_without_pinocchio(tmp_path):
    """Without Pinocchio the example says what it needs and writes
    nothing."""
    import subprocess
    import sys
    code = ('import sys; sys.modules["pinocchio"] = None\n'
            'sys.argv = ["robots_nfn.py", "--out", sys.argv[1]]\n'
            f'exec(open({str(ROOT / "examples" / "robots_nfn.py")!r}).read())')
    out = subprocess.run([sys.executable, '-c', code, str(tmp_path / 'o')],
                         capture_output=True, text=True, check=True).stdout
    assert 'needs Pinocchio and example-robot-data' in out
    assert not (tmp_path / 'o').exists()
