"""FMI 3.0 FMUs through the same entry points as FMI 2.0 ones: a bouncing
ball (state events, an Int32 output) and a mass-spring-damper (an input, a
state-only output, a direct-feedthrough output, Int8 / Boolean parameters,
a Float32 output, directional derivatives, terminateSimulation) run as
Model Exchange blocks (fmu_plant + nfblocks.simulate) and as Co-Simulation
FMUs (cosimulate), and agree with fmpy's own simulation of the same files
and with their FMI 2.0 twins (tests/hybrid_fmus.py, test_fmu_foreign.py)."""

import copy
import ctypes
import pickle
import warnings

import numpy as np
import pytest

fmpy = pytest.importorskip('fmpy')


import fmi3_fmus as f3                                    # noqa: E402
if f3.compiler() is None:
    pytest.skip('no C compiler', allow_module_level=True)
import hybrid_fmus as hf                                  # noqa: E402

import control as ct                                      # noqa: E402
from scipy.integrate import solve_ivp                     # noqa: E402

import nfblocks as nfb                                    # noqa: E402
from nfblocks import fmu as nfmu                          # noqa: E402
from nfblocks.fmu import _fmi                             # noqa: E402

TOL = dict(rtol=1e-10, atol=1e-12)
MAPPING = {'F': 'u', 'pos': 'y', 'x': 'x', 'v': 'v'}


@pytest.fixture(scope='module')
def fmus(tmp_path_factory):
    """The FMI 3.0 test FMUs (and broken variants), built once."""
    root = tmp_path_factory.mktemp('fmi3')
    build = f3.build_fmi3_fmu
    return {
        'ball': build(root / 'ball', 'ball3', f3.BALL3_C, f3.BALL3_XML),
        'msd': build(root / 'msd', 'msd3', f3.MSD3_C, f3.MSD3_XML),
        'no_der': build(root / 'noder', 'ball3', f3.BALL3_C, f3.BALL3_XML,
                        cflags=['-DNO_DERIVATIVES'], fmu_name='ball3_noder'),
        'array': build(root / 'array', 'msd3', f3.MSD3_C, f3.MSD3_ARRAY_XML,
                       validate=False, fmu_name='msd3_array'),
        'token': build(root / 'token', 'msd3', f3.MSD3_C,
                       f3.MSD3_XML.replace(f3.MSD3_TOKEN, '{not-the-token}'),
                       fmu_name='msd3_token'),
    }


@pytest.fixture(scope='module')
def ball2(tmp_path_factory, build_c_fmu):
    """The FMI 2.0 twin of the ball."""
    return build_c_fmu(tmp_path_factory.mktemp('ball2'), 'ball', hf.BALL_C, hf.BALL_XML)


@pytest.fixture(scope='module')
def msd2(tmp_path_factory, build_c_fmu):
    """The FMI 2.0 twin of the mass-spring-damper (test_fmu_foreign.py's FMU)."""
    import test_fmu_foreign as foreign
    return build_c_fmu(tmp_path_factory.mktemp('msd2'), 'msd', foreign.C_SOURCE,
                       foreign.MODEL_DESCRIPTION)


def _controller():
    return ct.NonlinearIOSystem(None, lambda t, x, u, p: 20.0 * (1.0 - u), inputs=['y'],
                                outputs=['u'], name='ctrl')


def _meter():
    return ct.nlsys(None, lambda t, x, u, params: np.array([9.81 * u[0] + 0.5 * u[1] ** 2]),
                    inputs=['h_out', 'v_out'], outputs=['energy'], name='meter')


def _exact_msd(T, mass=2.0, k=8.0, c=0.4, law=lambda y: 20.0 * (1 - y)):
    sol = solve_ivp(lambda t, z: [z[1], (law(z[0]) - k * z[0] - c * z[1]) / mass],
                    (0, T), [0.1, 0.0], rtol=1e-11, atol=1e-12, dense_output=True)
    return sol.sol


# ----------------------------------------------------------- the model description
def test_model_description_reads_in_the_fmi2_vocabulary(fmus, ball2):
    lib = _fmi.load(fmus['msd'])
    try:
        md = lib.md
        assert lib.fmi3 and md.fmiVersion == '3.0'
        types = {v.name: (v.type, v.fmi_type) for v in md.modelVariables}
        assert types['x'] == ('Real', 'Float64') and types['pos32'] == ('Real', 'Float32')
        assert types['gear'] == ('Integer', 'Int8')
        assert types['damped'] == ('Boolean', 'Boolean')
        assert [d.variable.derivative.name for d in md.derivatives] == ['x', 'v']
        deps = {u.variable.name: [w.name for w in u.dependencies] for u in md.outputs}
        assert deps == {'pos': ['x'], 'acc': ['x', 'v', 'F'], 'pos32': ['x']}
        # the references between variables point to the normalized variables
        assert all(d.variable.derivative is lib.variables[d.variable.derivative.name]
                   for d in md.derivatives)
        assert md.modelExchange.needsCompletedIntegratorStep
        assert md.modelExchange.providesDirectionalDerivative
        assert md.coSimulation.canHandleVariableCommunicationStepSize
        assert md.numberOfEventIndicators == 0
    finally:
        lib.release()
    lib3, lib2 = _fmi.load(fmus['ball']), _fmi.load(ball2)
    try:
        # event indicators: ModelStructure EventIndicator elements in FMI 3.0
        assert lib3.md.numberOfEventIndicators == lib2.md.numberOfEventIndicators == 1
        assert not lib3.md.modelExchange.needsCompletedIntegratorStep
        for md in (lib3.md, lib2.md):
            assert [d.variable.derivative.name for d in md.derivatives] == ['h', 'v']
        assert [(v.name, v.type) for v in lib3.md.modelVariables if v.causality == 'output'] \
            == [(v.name, v.type) for v in lib2.md.modelVariables if v.causality == 'output']
    finally:
        lib3.release()
        lib2.release()


# ------------------------------------------------------------------ Model Exchange
@pytest.fixture(scope='module')
def ball_runs(fmus, ball2):
    t = np.linspace(0, 2.5, 251)
    runs = {}
    for key, path in (('fmi3', fmus['ball']), ('fmi2', ball2)):
        block = nfmu.fmu_plant(path)
        runs[key] = (block, nfb.simulate(block, t, **TOL))
    return t, runs


def test_ball_model_exchange_matches_fmpy_and_its_fmi2_twin(fmus, ball_runs):
    t, runs = ball_runs
    ball, resp = runs['fmi3']
    assert ball.events is not None and ball.events.n == 1
    assert ball.state_labels == ['h', 'v'] and ball.x0.tolist() == [1.0, 0.0]
    ours = np.array([e.time for e in resp.block_events])
    ref = f3.fmpy_me(fmus['ball'], 2.5)
    theirs = hf.fmpy_event_times(ref)
    exact = hf.ball_impact_times()
    exact = exact[exact <= 2.5]
    assert len(ours) == len(theirs) == len(exact) == 11
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ours, exact, rtol=0, atol=1e-12)
    # the FMI 2.0 twin: the same model behind the other standard, the same run
    ball2, resp2 = runs['fmi2']
    assert ball2.state_labels == ball.state_labels
    assert [e.time for e in resp2.block_events] == pytest.approx(list(ours), abs=1e-14)
    np.testing.assert_allclose(resp.states, resp2.states, rtol=0, atol=1e-14)
    # fmpy's rows at the output times (event rows left out) and the exact solution
    rt = np.asarray(ref['time'])
    keep = np.isin(np.round(rt, 9), np.round(t, 9))
    keep[1:] &= np.diff(rt) > 0
    keep[:-1] &= np.diff(rt) > 0
    idx = np.searchsorted(np.round(t, 9), np.round(rt[keep], 9))
    np.testing.assert_allclose(resp.states[0, idx], ref['h_out'][keep], atol=1e-7)
    h, v, k = hf.ball_analytic(t)
    np.testing.assert_allclose(resp.states[0], h, atol=1e-7)
    np.testing.assert_allclose(resp.outputs[ball.output_labels.index('v_out')], v, atol=1e-6)
    # the Int32 output, through the FMI 2.0 fmi2GetInteger
    vr = (ctypes.c_uint * 1)(ball.model_description.modelVariables[9].valueReference)
    n = np.zeros(1, dtype=np.intc)
    ball.fmu.call('fmi2GetInteger', vr, 1, n.ctypes.data)
    assert n[0] == 11
    if 'bounces' in ball.output_labels:      # numeric outputs exposed by the block
        np.testing.assert_array_equal(resp.outputs[ball.output_labels.index('bounces')], k)


def test_ball_reruns_after_fmi3reset_and_copies(fmus):
    ball = nfmu.fmu_plant(fmus['ball'])
    a = nfb.simulate(ball, 1.2, **TOL)
    b = nfb.simulate(ball, 1.2, **TOL)
    assert len(a.block_events) == 2
    np.testing.assert_array_equal(a.states, b.states)
    for other in (copy.deepcopy(ball), pickle.loads(pickle.dumps(ball))):
        c = nfb.simulate(other, 1.2, **TOL)
        np.testing.assert_array_equal(c.states, a.states)


def test_msd_model_exchange_in_a_loop_matches_exact_fmpy_and_its_twin(fmus, msd2):
    plant = nfmu.fmu_plant(fmus['msd'], mapping=MAPPING, parameters={'c': 0.6})
    assert plant.input_labels == ['u'] and plant.output_labels == ['y', 'acc', 'pos32']
    assert plant.state_labels == ['x', 'v']
    np.testing.assert_array_equal(plant.feedthrough, [[False], [True], [False]])
    np.testing.assert_array_equal(plant.x0, [0.1, 0.0])
    twin = nfmu.fmu_plant(msd2, mapping=MAPPING, parameters={'c': 0.6})
    loops = [ct.interconnect([p, _controller()], inputs=[], outputs=['y', 'u', 'acc'],
                             check_unused=False) for p in (plant, twin)]
    resp, resp2 = (nfb.simulate(lp, 5.0, X0=plant.x0, **TOL) for lp in loops)
    assert resp.backend == 'scheduled'
    exact = _exact_msd(5.0, c=0.6)(resp.time)
    np.testing.assert_allclose(resp.outputs[0], exact[0], atol=1e-7)
    np.testing.assert_allclose(resp.time, resp2.time, rtol=0, atol=1e-14)
    np.testing.assert_allclose(resp.outputs, resp2.outputs, rtol=0, atol=1e-12)
    # the feedthrough output acc = (u - k x - c v) / m, the Float32 output pos32
    out = plant._out(0.0, np.array([0.2, 0.5]), np.array([3.0]))
    np.testing.assert_allclose(out[:2], [0.2, (3.0 - 8 * 0.2 - 0.6 * 0.5) / 2.0], rtol=1e-15)
    assert out[2] == float(np.float32(0.2))
    np.testing.assert_allclose(out[:2], twin._out(0.0, np.array([0.2, 0.5]), np.array([3.0])),
                               rtol=1e-15)


def test_msd_model_exchange_matches_fmpy_open_loop(fmus):
    ref = f3.fmpy_me(fmus['msd'], 3.0, output_interval=0.05)
    plant = nfmu.fmu_plant(fmus['msd'])
    t = np.asarray(ref['time'])
    resp = nfb.simulate(plant, t, inputs=np.zeros((1, t.size)), **TOL)
    np.testing.assert_allclose(resp.outputs[plant.output_labels.index('pos')], ref['pos'],
                               atol=1e-8)
    np.testing.assert_allclose(resp.outputs[plant.output_labels.index('acc')], ref['acc'],
                               atol=1e-7)
    exact = _exact_msd(3.0, law=lambda y: 0.0)(t)
    np.testing.assert_allclose(resp.states, exact, atol=1e-8)


def test_int8_and_boolean_parameters_and_directional_derivatives(fmus):
    plant = nfmu.fmu_plant(fmus['msd'], parameters={'gear': 2, 'damped': False})
    out = plant._out(0.0, np.array([0.2, 0.5]), np.array([3.0]))
    assert out[1] == pytest.approx((2 * 3.0 - 8 * 0.2) / 2.0, rel=1e-15)
    inst = plant.fmu
    gear, damped = (plant.model_description.modelVariables[i] for i in (13, 14))
    assert (gear.name, damped.name) == ('gear', 'damped')
    val = np.zeros(2, dtype=np.intc)
    inst.call('fmi2GetInteger', _fmi._vr_array([gear.valueReference]), 1, val.ctypes.data)
    inst.call('fmi2GetBoolean', _fmi._vr_array([damped.valueReference]), 1,
              val[1:].ctypes.data)
    assert val.tolist() == [2, 0]
    # mixed Float64 / Float32 value references in one fmi2GetReal (x = 0.2
    # as _out left it)
    assert inst.get_real([6, 12, 1]).tolist() == [0.2, float(np.float32(0.2)), 0.2]
    # fmi2GetDirectionalDerivative -> fmi3GetDirectionalDerivative: d(der(v), acc)/d(x, v, F)
    seed, sens = np.array([1.0, 10.0, 100.0]), np.zeros(2)
    inst.call('fmi2GetDirectionalDerivative', _fmi._vr_array([4, 7]), 2,
              _fmi._vr_array([1, 2, 5]), 3, seed.ctypes.data, sens.ctypes.data)
    np.testing.assert_allclose(sens, (-8 / 2 * 1 + 0 * 10 + 2 / 2 * 100) * np.ones(2))
    # the block's Jacobian (from the directional derivatives when the block
    # uses them, else by central differences); damped=False: no damping
    A, B, C, D = plant.jacobian(0.0, np.array([0.2, 0.5]), np.array([3.0]))
    np.testing.assert_allclose(A, [[0, 1], [-4, 0]], atol=1e-7)
    np.testing.assert_allclose(B, [[0], [1]], atol=1e-7)
    np.testing.assert_allclose(C, [[1, 0], [-4, 0], [1, 0]], atol=1e-7)
    np.testing.assert_allclose(D, [[0], [1], [0]], atol=1e-7)


# ------------------------------------------------------------------- Co-Simulation
def test_ball_co_simulation_matches_fmpy_and_its_fmi2_twin(fmus, ball2):
    t = np.linspace(0, 1.6, 161)
    resp = nfmu.cosimulate(fmus['ball'], _meter(), 1.6, 0.01)
    resp2 = nfmu.cosimulate(ball2, _meter(), 1.6, 0.01)
    h = resp.outputs[resp.output_labels.index('h_out')]
    np.testing.assert_allclose(resp.time, t, atol=1e-12)
    np.testing.assert_array_equal(resp.outputs, resp2.outputs)
    ref = f3.fmpy_cs(fmus['ball'], 1.6, 0.01)
    np.testing.assert_allclose(ref['time'], t, atol=1e-12)
    np.testing.assert_allclose(h, ref['h_out'], atol=1e-12)
    # exact flight between the impacts, located exactly: the closed form
    np.testing.assert_allclose(h, hf.ball_analytic(t)[0], atol=1e-9)
    np.testing.assert_allclose(ref['bounces'], hf.ball_analytic(t)[2])


def test_msd_co_simulation_in_a_loop_matches_its_twin_and_fmpy(fmus, msd2):
    tp = np.linspace(0, 5, 51)
    resp = nfmu.cosimulate(fmus['msd'], _controller(), 5.0, 1e-3, mapping=MAPPING,
                           timepts=tp)
    resp2 = nfmu.cosimulate(msd2, _controller(), 5.0, 1e-3, mapping=MAPPING, timepts=tp)
    d = ct.config.defaults['iosys.state_name_delim']
    assert resp.state_labels == resp2.state_labels == [f'plant{d}x', f'plant{d}v']
    assert set(resp.output_labels) == {'y', 'acc', 'pos32', 'u'}
    for lab in resp2.output_labels:
        np.testing.assert_array_equal(resp.outputs[resp.output_labels.index(lab)],
                                      resp2.outputs[resp2.output_labels.index(lab)])
    np.testing.assert_array_equal(resp.states, resp2.states)
    y = resp.outputs[resp.output_labels.index('y')]
    assert np.abs(y - _exact_msd(5.0)(resp.time)[0]).max() < 2e-3
    # open loop (F keeps its start value 0) against fmpy's own run of the file
    ref = f3.fmpy_cs(fmus['msd'], 1.0, 1e-3)
    copy_y = ct.nlsys(None, lambda t, x, u, p: u, inputs=['pos'], outputs=['pos_seen'],
                      name='seen')
    ol = nfmu.cosimulate(fmus['msd'], copy_y, 1.0, 1e-3)
    np.testing.assert_allclose(ol.time, ref['time'], atol=1e-12)
    np.testing.assert_allclose(ol.outputs[ol.output_labels.index('pos')], ref['pos'],
                               rtol=0, atol=1e-12)


def test_terminate_simulation_ends_a_co_simulation(fmus):
    with pytest.warns(nfmu.FMUTerminated, match=r'asked to terminate at t = 0\.5'):
        resp = nfmu.cosimulate(fmus['msd'], _controller(), 2.0, 0.01, mapping=MAPPING,
                               parameters={'t_stop': 0.5})
    assert resp.terminated and resp.success
    assert resp.time[-1] == pytest.approx(0.5, abs=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter('error', nfmu.FMUTerminated)
        full = nfmu.cosimulate(fmus['msd'], _controller(), 0.5, 0.01, mapping=MAPPING)
    assert not full.terminated
    np.testing.assert_array_equal(full.outputs, resp.outputs)


# --------------------------------------------------------------------------- errors
def test_fmu_log_messages_reach_the_errors(fmus):
    path = str(fmus['msd'])
    for run in (lambda: nfmu.fmu_plant(path, parameters={'mass': -1.0}),
                lambda: nfmu.cosimulate(path, _controller(), 1.0, 0.01, mapping=MAPPING,
                                        parameters={'mass': -1.0})):
        with pytest.raises(nfmu.FMUCallError) as info:
            run()
        err = info.value
        assert err.function == 'fmi3ExitInitializationMode' and err.status == 'Error'
        assert 'mass = -1 must be > 0' in str(err) and path in str(err)
    with pytest.raises(nfmu.FMUCallError, match=r'fmi3SetInt8.*out of the range of Int8'):
        nfmu.fmu_plant(path, parameters={'gear': 300})
    with pytest.raises(nfmu.FMUCallError,
                       match=r'fmi3InstantiateModelExchange returned NULL.*'
                             r'wrong instantiationToken') as info:
        nfmu.fmu_plant(fmus['token'])
    assert str(fmus['token']) in str(info.value)


def test_a_missing_function_names_the_file_and_the_function(fmus):
    path = str(fmus['no_der'])
    with pytest.raises(nfmu.FMULoadError,
                       match=r'does not export fmi3GetContinuousStateDerivatives.*'
                             r'Model Exchange') as info:
        nfmu.fmu_plant(path)
    assert path in str(info.value) and info.value.path == path
    # Co-Simulation does not need it
    resp = nfmu.cosimulate(path, _meter(), 0.2, 0.01)
    assert resp.success and resp.time[-1] == pytest.approx(0.2)


@pytest.mark.parametrize('entry', ['fmu_plant', 'cosimulate'])
def test_variables_with_dimensions_are_refused(fmus, entry):
    path = str(fmus['array'])
    with pytest.raises(nfmu.FMULoadError, match=r"variable 'xs' with dimensions.*"
                                                r"scalar variables only") as info:
        if entry == 'fmu_plant':
            nfmu.fmu_plant(path)
        else:
            nfmu.cosimulate(path, _controller(), 1.0, 0.01, mapping=MAPPING)
    assert path in str(info.value) and info.value.path == path


def test_an_fmi3_binary_in_the_fmi2_folder_is_refused_saying_where(fmus, tmp_path):
    import zipfile
    src = zipfile.ZipFile(fmus['ball'])
    path = tmp_path / 'wrong_folder.fmu'
    with zipfile.ZipFile(path, 'w') as zf:
        for info in src.infolist():
            name = info.filename.replace(f'binaries/{fmpy.platform_tuple}/',
                                         f'binaries/{fmpy.platform}/')
            zf.writestr(name, src.read(info))
    with pytest.raises(nfmu.FMULoadError, match=rf"binaries/{fmpy.platform_tuple}/ball3.*"
                                                r"FMI 3\.0.*binaries for \['" + fmpy.platform):
        nfmu.fmu_plant(path)
