"""The co-simulation master (nfblocks.fmu.cosimulate): the algebraic loop
through an FMU output with direct feedthrough (consistent start, second-order
coupling), the communication step adapted to an error estimate or checked
against it, Integer and Boolean inputs and outputs.

The numbers asserted here are measured, not wall-clock times; the tests
print them (``pytest -s``)."""

import os
import shutil
import warnings

import numpy as np
import pytest

fmpy = pytest.importorskip('fmpy')
CC = shutil.which(os.environ.get('CC', 'cc')) or shutil.which('gcc')
if CC is None:
    pytest.skip('no C compiler', allow_module_level=True)

import control as ct                                      # noqa: E402
from scipy.linalg import expm                             # noqa: E402

import nfblocks as nfb                                    # noqa: E402
from nfblocks import fmu as nfmu                          # noqa: E402
from nfblocks.engine.simulation import SimulationDiverged  # noqa: E402
from nfblocks.paper.scenarios import build                # noqa: E402

# exported from nfblocks.fmu once its __init__ lists them; the module has them
CouplingErrorWarning = nfmu.CouplingErrorWarning
CouplingLoopWarning = nfmu.CouplingLoopWarning
CouplingLoopError = nfmu.CouplingLoopError


import test_fmu_foreign as foreign        # noqa: E402  the msd FMU: acc has direct feedthrough
import test_fmu_broken as broken          # noqa: E402  the knobs FMU: Integer and Boolean inputs
import hybrid_fmus as hybrid              # noqa: E402  the stair FMU: Integer and Boolean outputs


@pytest.fixture(scope='module')
def msd_fmu(tmp_path_factory, build_c_fmu):
    return build_c_fmu(tmp_path_factory.mktemp('msd'), 'msd', foreign.C_SOURCE,
                       foreign.MODEL_DESCRIPTION)


@pytest.fixture(scope='module')
def stair_fmu(tmp_path_factory, build_c_fmu):
    return build_c_fmu(tmp_path_factory.mktemp('stair'), 'stair', hybrid.STAIR_C,
                       hybrid.STAIR_XML)


@pytest.fixture(scope='module')
def knobs_fmu(tmp_path_factory, build_c_fmu):
    return build_c_fmu(tmp_path_factory.mktemp('knobs'), 'knobs', broken.KNOBS_C,
                       broken.KNOBS_MD)


# ------------------------------------------------ the feedthrough loop
# msd FMU: m x'' = F - k x - c v, outputs pos = x and acc = x'' (direct
# feedthrough from F).  The controller integrates acc into a velocity
# estimate vh and feeds acc back: F = Kp (r - pos) - Kd vh - Ka acc, so
# acc = (F - k x - c v) / m and F depend on each other (an algebraic loop).
# With Ka > m the plain substitution diverges (its gain is -Ka / m): the
# master must switch to Newton.
MSD = dict(m=2.0, k=8.0, c=0.4)
KP, KD, R = 20.0, 4.0, 1.0
MAPPING = {'F': 'u', 'pos': 'y', 'x': 'x', 'v': 'v'}


def _controller(ka):
    return ct.nlsys(lambda t, x, u, p: [u[1]],
                    lambda t, x, u, p: [KP * (R - u[0]) - KD * x[0] - ka * u[1]],
                    inputs=['y', 'acc'], outputs=['u'], states=['vh'], name='ctrl')


def _exact(t, ka):
    """The continuous loop, exactly: z = (x, v, vh), affine in z."""
    m, k, c = MSD['m'], MSD['k'], MSD['c']
    M = m + ka
    row = [(-KP - k) / M, -c / M, -KD / M]
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1, :3] = A[2, :3] = row
    A[1, 3] = A[2, 3] = KP * R / M
    z = np.array([(expm(A * tt) @ np.array([0.1, 0.0, 0.0, 1.0]))[:3] for tt in t]).T
    acc = (KP * (R - z[0]) - KD * z[2] - k * z[0] - c * z[1]) / M
    u = KP * (R - z[0]) - KD * z[2] - ka * acc
    return z, acc, u


def _msd_run(fmu, ka, step, T=2.0, **kw):
    tp = np.linspace(0.0, T, 11)
    resp = nfmu.cosimulate(fmu, _controller(ka), T, step, mapping=MAPPING, timepts=tp, **kw)
    out = {lab: resp.outputs[resp.output_labels.index(lab)] for lab in ('y', 'acc', 'u')}
    return resp, out


@pytest.mark.parametrize('ka', [3.0, 1.0, 0.0])      # Newton, substitution, no loop
@pytest.mark.parametrize('hold', ['extrapolate', 'sample'])
def test_feedthrough_fmu_starts_consistent(msd_fmu, ka, hold):
    """The FMU's feedthrough output at t0 is that of the continuous loop:
    its input is set from the loop before initialization ends."""
    resp, out = _msd_run(msd_fmu, ka, 0.1, T=0.2, hold=hold)
    _, acc, u = _exact([0.0], ka)
    assert out['y'][0] == 0.1
    assert abs(out['acc'][0] - acc[0]) < 1e-12
    assert abs(out['u'][0] - u[0]) < 1e-12
    assert resp.loop_evaluations > 0 and resp.loop_failures == 0


def test_no_feedthrough_no_iteration(arm_fmu):
    """The arm's outputs are its states: the loop is never iterated."""
    sc = build(1, 'nfn', T=0.05)
    resp = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-2)
    assert resp.loop_evaluations == 0


def test_feedthrough_coupling_is_second_order(msd_fmu):
    """Errors at steps h and h/2.  The FMU integrates with explicit Euler
    sub-steps of 1e-5 s, an error of its own (~1.3e-5 in pos over 2 s, the
    same in every run): it is measured by a run at a step 16 times smaller
    and taken out by comparing with that run; the errors against the exact
    solution are asserted too, at steps where the coupling error dominates."""
    ka, T = 3.0, 2.0
    tp = np.linspace(0.0, T, 11)
    z, acc, _ = _exact(tp, ka)
    errs = {}
    for hold in ('extrapolate', 'sample'):
        runs = {h: _msd_run(msd_fmu, ka, h, T=T, hold=hold)[1] for h in (4e-2, 2e-2, 1e-2,
                                                                           1.25e-3)}
        fine = runs[1.25e-3]['y']
        exact_err = {h: float(np.abs(r['y'] - z[0]).max()) for h, r in runs.items()}
        coupling = {h: float(np.abs(r['y'] - fine).max()) for h, r in runs.items()
                    if h > 2e-3}
        errs[hold] = exact_err, coupling
        fmt = lambda d: ', '.join(f"{h * 1e3:g} ms {e:.3g}" for h, e in d.items())  # noqa
        print(f"\n{hold}: |pos - exact| {fmt(exact_err)}\n  |pos - run at 1.25 ms| "
              f"{fmt(coupling)}"
              f"\n  ratios exact {exact_err[4e-2] / exact_err[2e-2]:.2f} "
              f"{exact_err[2e-2] / exact_err[1e-2]:.2f}, coupling "
              f"{coupling[4e-2] / coupling[2e-2]:.2f} {coupling[2e-2] / coupling[1e-2]:.2f}")
    ex, co = errs['extrapolate']
    # the FMU's own error: the 1.25 ms run is within it of the exact solution
    assert ex[1.25e-3] < 2e-5
    for ratio in (ex[4e-2] / ex[2e-2], ex[2e-2] / ex[1e-2],
                  co[4e-2] / co[2e-2], co[2e-2] / co[1e-2]):
        assert 3.3 < ratio < 4.7
    assert ex[1e-2] < 1e-4
    # 'sample' stays first order (ratio 2), and far less accurate
    ex_s, _ = errs['sample']
    for ratio in (ex_s[4e-2] / ex_s[2e-2], ex_s[2e-2] / ex_s[1e-2]):
        assert 1.8 < ratio < 2.2
    assert ex_s[1e-2] > 20 * ex[1e-2]


def test_singular_algebraic_loop_warns_or_raises(msd_fmu):
    """Ka = -m makes the loop singular (acc = acc + const): no solution."""
    with pytest.raises(CouplingLoopError) as info:
        _msd_run(msd_fmu, -MSD['m'], 0.1, T=0.5, strict=True, loop_maxiter=20)
    err = info.value
    assert err.time == 0.0 and err.fmus == ['plant'] and err.signals == ['acc']
    assert err.residual > 1 and "'plant'" in str(err) and 't = 0' in str(err)
    with pytest.warns(CouplingLoopWarning, match=r"did not converge at t = 0.*residual"):
        try:
            resp, _ = _msd_run(msd_fmu, -MSD['m'], 0.1, T=0.5, loop_maxiter=20)
            assert resp.loop_failures > 0
        except (SimulationDiverged, nfmu.FMUError):
            pass


# ------------------------------------------------ the step: scenario 1
@pytest.fixture(scope='module')
def scenario():
    sc = build(1, 'nfn', T=1.0)
    # the scheduled backend: no compilation (the arm_fmu fixture gives the
    # session a fresh cache folder)
    ref = nfb.simulate(sc.system, sc.timepts, sc.U, sc.X0, rtol=1e-10, atol=1e-12,
                       backend='scheduled')
    return sc, ref


def _qerr(resp, ref):
    return float(np.abs(resp.outputs[:2] - ref.outputs[:2]).max())


def test_the_arm_fmu_can_roll_back(arm_fmu):
    """The bundled arm declares canGetAndSetFMUstate and exports the FMU
    state functions: the step-doubling estimate is available."""
    sc = build(1, 'nfn', T=0.1)
    with nfmu.Cosimulation(arm_fmu, sc.system, step='auto', tol=1e-3) as master:
        assert master.slaves[0].can_rollback and master.estimator == 'doubling'


def test_auto_step_meets_tol_with_fewer_steps(arm_fmu, scenario):
    sc, ref = scenario
    tol = 1e-3
    auto = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 'auto', tol=tol, timepts=sc.timepts)
    err_auto = _qerr(auto, ref)
    fixed = {}
    for step in (5e-3, 2e-3, 1e-3, 5e-4):
        r = nfmu.cosimulate(arm_fmu, sc.system, sc.T, step, timepts=sc.timepts)
        fixed[step] = (_qerr(r, ref), r.nsteps)
    ok = [s for s, (e, _) in fixed.items() if e <= tol]
    best = max(ok)                       # the largest fixed step within tol
    print(f"\nauto: error {err_auto:.3g} rad, {auto.nsteps} steps "
          f"({auto.steps.min():.3g} .. {auto.steps.max():.3g} s), {auto.nrejected} rejected, "
          f"{auto.ndosteps} fmi2DoStep rounds; fixed: "
          + ", ".join(f"{s:g} s: {e:.3g} rad in {n} steps" for s, (e, n) in fixed.items()))
    assert err_auto <= tol
    assert auto.estimator == 'doubling' and auto.max_coupling_error <= tol
    assert auto.nsteps < fixed[best][1]
    # even counting every fmi2DoStep (the estimate's and the rejected ones)
    assert auto.ndosteps < fixed[best][1]
    assert auto.nrejected > 0 and auto.steps.min() < auto.steps.max()
    assert auto.steps.sum() == pytest.approx(sc.T - 0.0)
    np.testing.assert_array_equal(auto.time, sc.timepts)


def test_auto_step_reruns_exactly(arm_fmu):
    sc = build(1, 'nfn', T=0.3)
    with nfmu.Cosimulation(arm_fmu, sc.system, step='auto', tol=1e-4) as master:
        a = master.run(sc.T)
        b = master.run(sc.T)
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.states, b.states)
    # no timepts: every accepted communication point is an output time
    np.testing.assert_allclose(np.diff(a.time), a.steps, rtol=1e-9)


def test_too_large_fixed_step_warns(arm_fmu, scenario):
    """5 ms with a sampled hold finishes 2e-2 rad off over 1 s (0.35 over
    10 s): with a tol it says so, and which step would do."""
    sc, ref = scenario
    plain = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 5e-3, hold='sample', timepts=sc.timepts)
    assert _qerr(plain, ref) > 1e-2
    with pytest.warns(CouplingErrorWarning, match=r"above tol = 0.001.*step 0.005 s is too "
                      r"large.*step='auto'") as rec:
        checked = nfmu.cosimulate(arm_fmu, sc.system, sc.T, 5e-3, hold='sample', tol=1e-3,
                                  timepts=sc.timepts)
    print('\n' + str(rec[0].message))
    assert checked.max_coupling_error > 1e-3 and checked.suggested_step < 5e-3
    assert checked.message == str(rec[0].message)
    # the estimate only watches: the run is the same as without it
    np.testing.assert_array_equal(checked.outputs, plain.outputs)
    # a step the estimate accepts
    with warnings.catch_warnings():
        warnings.simplefilter('error', CouplingErrorWarning)
        nfmu.cosimulate(arm_fmu, sc.system, 0.3, 1e-3, tol=0.1)


def test_unstable_fixed_step_says_a_smaller_step_is_needed(arm_fmu, scenario):
    sc, _ = scenario
    with pytest.raises(nfmu.FMUCallError, match=r"state became non-finite.*step \(0.01 s\) "
                       r"is probably too large.*step='auto'") as info:
        nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-2)
    assert info.value.status == 'Discard' and info.value.time == pytest.approx(0.05)
    # with an estimate, the message has its largest value before the blow-up
    with pytest.raises(nfmu.FMUCallError, match='largest coupling-error estimate so far'):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', CouplingErrorWarning)
            nfmu.cosimulate(arm_fmu, sc.system, sc.T, 1e-2, tol=1e-3)


def test_auto_step_without_rollback_uses_the_defect(msd_fmu):
    """The msd FMU cannot save its state: the defect of the held input (in
    N here) sets the step; no step is rejected."""
    ka, T = 3.0, 2.0
    tp = np.linspace(0.0, T, 11)
    resp = nfmu.cosimulate(msd_fmu, _controller(ka), T, 'auto', tol=1e-3, mapping=MAPPING,
                           timepts=tp)
    z, _, _ = _exact(tp, ka)
    err = float(np.abs(resp.outputs[resp.output_labels.index('y')] - z[0]).max())
    print(f"\nmsd, defect estimate, tol 1e-3 N: {resp.nsteps} steps "
          f"({resp.steps.min():.3g} .. {resp.steps.max():.3g} s), pos error {err:.3g}")
    assert resp.estimator == 'defect' and resp.nrejected == 0
    assert resp.steps.min() < resp.steps.max() and err < 1e-3
    with pytest.raises(ValueError, match=r"estimator='doubling' needs.*\['plant'\]"):
        nfmu.cosimulate(msd_fmu, _controller(ka), T, 'auto', tol=1e-3, mapping=MAPPING,
                        estimator='doubling')


@pytest.mark.parametrize('kwargs, exc, phrase', [
    (dict(step='auto'), ValueError, r"step='auto' needs tol"),
    (dict(step='fast'), ValueError, r"step must be a number > 0 \(s\) or 'auto'"),
    (dict(step=1e-3, max_step=1e-2), ValueError, r"max_step apply to step='auto' only"),
    (dict(step='auto', tol=-1.0), ValueError, r"tol .* > 0"),
    (dict(step='auto', tol=1e-3, min_step=1e-2, max_step=1e-3), ValueError, 'min_step'),
    (dict(step=1e-3, tol=1e-3, estimator='richardson'), ValueError, 'estimator must be'),
    (dict(step=1e-3, tol=1e-3, error_signals='q[0]'), TypeError, 'error_signals'),
    (dict(step=1e-3, tol=1e-3, error_signals=['tau_d[0]']), ValueError,
     r"error_signals \['tau_d\[0\]'\] are not among"),
    (dict(step=1e-3, loop_tol=0.0), ValueError, 'loop_tol'),
    (dict(step=1e-3, loop_maxiter=0), ValueError, 'loop_maxiter'),
    (dict(step=1e-3, strict='yes'), TypeError, 'strict'),
])
def test_new_arguments_are_checked(arm_fmu, kwargs, exc, phrase):
    sc = build(1, 'nfn', T=0.1)
    kwargs = dict(kwargs)
    step = kwargs.pop('step')
    with pytest.raises(exc, match=phrase):
        nfmu.cosimulate(arm_fmu, sc.system, sc.T, step, **kwargs)


# ------------------------------------------------ Integer and Boolean
def test_integer_and_boolean_outputs_reach_python_blocks(stair_fmu):
    """The stair's Integer count and Boolean odd feed a Python block that
    sets the stair's discrete Real input gain: 2 while count is odd."""
    gain = ct.nlsys(None, lambda t, x, u, p: [1.0 + u[1]], inputs=['count', 'odd'],
                    outputs=['gain'], name='g')
    T, step = 3.5, 0.25
    resp = nfmu.cosimulate(stair_fmu, gain, T, step)
    lab = resp.output_labels
    assert {'count', 'odd', 'y', 'x_out', 'gain'} <= set(lab)
    assert resp.signal_types['count'] == 'Integer'
    assert resp.signal_types['odd'] == 'Boolean'
    assert resp.signal_types['y'] == resp.signal_types['gain'] == 'Real'
    get = lambda n: resp.outputs[lab.index(n)]  # noqa: E731
    t = resp.time
    k = np.floor(t + 1e-12)
    np.testing.assert_array_equal(get('count'), k)
    np.testing.assert_array_equal(get('odd'), k % 2)
    np.testing.assert_array_equal(get('gain'), 1 + k % 2)
    # x' = gain count, the gain set at the communication points (exact: the
    # events are on the grid)
    rate = (1 + k % 2) * k
    x = np.concatenate(([0.0], np.cumsum(rate[:-1] * np.diff(t))))
    np.testing.assert_allclose(get('x_out'), x, rtol=0, atol=1e-12)
    assert resp.outputs.dtype == float


def test_integer_and_boolean_inputs_are_set_and_checked(knobs_fmu):
    """The knobs FMU: Integer input ni (nout = 2 ni feeds through), Boolean
    input bi, set from a Python block's float outputs."""
    def out(t, x, u, p, ni=3.0):
        return [-0.5 * u[0], ni if t < 0.5 else ni + 1.0, 1.0]
    ctrl = ct.nlsys(None, out, inputs=['y'], outputs=['u', 'ni', 'bi'], name='ctrl')
    with nfmu.Cosimulation(knobs_fmu, ctrl, step=0.1) as master:
        resp = master.run(1.0)
        inst = master.slaves[0].inst
        import ctypes
        buf = (ctypes.c_int * 1)()
        inst.call('fmi2GetBoolean', (ctypes.c_uint * 1)(0), 1, buf)
        assert buf[0] == 1
    nout = resp.outputs[resp.output_labels.index('nout')]
    assert resp.signal_types['nout'] == 'Integer'
    np.testing.assert_array_equal(nout, np.where(resp.time < 0.5 - 1e-12, 6.0, 8.0))
    bad = ct.nlsys(None, lambda t, x, u, p: [0.0, 2.5, 1.0], inputs=['y'],
                   outputs=['u', 'ni', 'bi'], name='ctrl')
    with pytest.raises(nfmu.FMUValueError, match=r"Integer input 'ni'.*knobs.*got 2.5 at t = 0"):
        nfmu.cosimulate(knobs_fmu, bad, 1.0, 0.1)
    worse = ct.nlsys(None, lambda t, x, u, p: [0.0, 1.0, 0.5], inputs=['y'],
                     outputs=['u', 'ni', 'bi'], name='ctrl')
    with pytest.raises(nfmu.FMUValueError, match=r"Boolean input 'bi'.*0 or 1.*got 0.5"):
        nfmu.cosimulate(knobs_fmu, worse, 1.0, 0.1)


def test_blocks_with_events_in_the_rest_are_refused(stair_fmu):
    """The master integrates the rest without locating events: a block of
    the rest with Events is refused, naming it, not run wrongly."""
    def tick(t, x, u, p, info):
        return nfb.EventResult(x=[2.0])
    gain = nfb.Block(lambda t, x, u, p, dx: dx.fill(0.0), None, inputs=[],
                     outputs=['gain'], states=['g'], x0=[1.0], name='gainer',
                     events=nfb.Events(times=[0.5], update=tick))
    with pytest.raises(ValueError, match=r"\['gainer'\].*declare events.*nfblocks.simulate"):
        nfmu.cosimulate(stair_fmu, [gain], 1.0, 0.01)


# ------------------------------------------------ the rest's integrator
TF = 0.1          # time constant of the controller's derivative filter (s)


def _filtered_pd():
    """PD control of the msd position with a filtered derivative: the rest
    of the loop has a state of its own (xf, xf' = (y - xf) / TF), so the
    error of its integrator shows in the run."""
    return ct.nlsys(lambda t, x, u, p: [(u[0] - x[0]) / TF],
                    lambda t, x, u, p: [KP * (R - u[0]) - KD * (u[0] - x[0]) / TF],
                    inputs=['y'], outputs=['u'], states=['xf'], name='ctrl')


def test_rest_integrated_with_every_fixed_step_method(msd_fmu):
    """Euler and Heun integrate the rest of the loop as RK4 does.  At one
    communication step, a run differs from the RK4 run by the method's
    global error, C dt**order (1 + O(dt / TF)) in its step dt = step /
    substeps (RK4's own error is O(dt**4), negligible here), so halving dt
    divides the difference by 2**order, within dt / TF."""
    T, step = 2.0, 0.02
    tp = np.linspace(0.0, T, 11)

    def states(method, substeps):
        return nfmu.cosimulate(msd_fmu, _filtered_pd(), T, step, mapping=MAPPING, timepts=tp,
                               method=method, substeps=substeps).states

    ref = states('RK4', 8)
    for method, order in (('Euler', 1), ('Heun', 2)):
        subs = (2, 4, 8)
        errs = [float(np.abs(states(method, m) - ref).max()) for m in subs]
        print(f"\n{method}: |x - x_RK4| at substeps {subs}: "
              + ", ".join(f"{e:.3g}" for e in errs))
        for m, coarse, fine in zip(subs, errs, errs[1:]):
            dt = step / m
            assert abs(coarse / fine / 2 ** order - 1) < dt / TF, (method, m, coarse / fine)
