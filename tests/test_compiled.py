"""The compiled backend (nfblocks.engine.compiled) on small loops of user
Blocks, StateSpace gains and summing junctions."""

import math
import os
import re
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

numba = pytest.importorskip('numba', reason='the compiled backend needs '
                            'numba')
pytest.importorskip('CyRK', reason='the compiled backend integrates with '
                    'CyRK')

import control as ct                                    # noqa: E402
import scipy.integrate                                  # noqa: E402

import nfblocks as nfb                                  # noqa: E402
from nfblocks.engine import compiled                    # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# --- user blocks (module-level kernels: importable, disk-cacheable) ----------

def osc_update(t, x, u, p, dx):
    """A damped oscillator with a nonlinear spring, forced by u[0]."""
    dx[0] = x[1]
    dx[1] = (u[0] - p.c * x[1] - p.k * x[0]
             - p.k3 * x[0] ** 3) / p.m


def osc_output(t, x, u, p, y):
    y[0] = x[0]
    y[1] = x[1]


def pid_update(t, x, u, p, dx):
    dx[0] = u[0]                       # integral of the error


def pid_output(t, x, u, p, y):
    y[0] = p.Kp * u[0] + p.Ki * x[0] + p.Kd * u[1]


def sine_output(t, x, u, p, y):
    for i in range(p.n):
        y[i] = p.amp[i] * math.sin(p.omega * t + p.phase[i])
    y[p.n] = p.amp[0] * p.omega * math.cos(p.omega * t + p.phase[0])


def gate_output(t, x, u, p, y):
    """A disturbance window [t_on, t_off) (a breakpoint each side)."""
    y[0] = p.level if p.t_on <= t < p.t_off else 0.0


def mat_output(t, x, u, p, y):
    """y = G u with a (2, 2) param matrix and a constant index map."""
    for i in range(2):
        s = 0.0
        for j in range(2):
            s += p.G[i, j] * u[p.perm[j]]
        y[i] = s * p.scale


def oscillator(name='plant', **kw):
    return nfb.Block(osc_update, osc_output, inputs=['f'],
                     outputs=['q', 'dq'], states=['x0', 'x1'],
                     params=dict(dict(m=1.0, c=0.4, k=4.0, k3=0.5), **kw),
                     x0=[0.3, 0.0], feedthrough=False, name=name)


def pid(name='pid', **kw):
    return nfb.Block(pid_update, pid_output, inputs=['e', 'de'],
                     outputs=['u'], states=['ie'],
                     params=dict(dict(Kp=20.0, Ki=2.0, Kd=6.0), **kw),
                     feedthrough=True, name=name)


def sine(name='ref'):
    return nfb.Block(None, sine_output, inputs=[], outputs=['r', 'r2', 'dr'],
                     params={'amp': np.array([1.0, 0.5]), 'omega': 2.0},
                     constants={'n': 2, 'phase': np.array([0.0, 0.3])},
                     name=name)


def gate(name='gate', t_on=0.35, t_off=0.7):
    return nfb.Block(None, gate_output, inputs=[], outputs=['d'],
                     params={'level': 3.0},
                     constants={'t_on': t_on, 't_off': t_off},
                     breakpoints=(t_on, t_off), name=name)


def make_loop(nested=True, external=True):
    """A tracking loop: reference - plant -> error (summing junctions) ->
    PID -> + gate disturbance + external input w -> StateSpace gain ->
    plant; a matrix block and a first-order StateSpace filter on the side.
    ``nested``: the error junctions and the PID in an inner interconnect."""
    ref, plant = sine(), oscillator()
    err = ct.summing_junction(inputs=['r', '-q'], output='e', name='err')
    derr = ct.summing_junction(inputs=['dr', '-dq'], output='de',
                               name='derr')
    ctrl = pid()
    ins = ['u', 'd', 'w'] if external else ['u', 'd']
    tsum = ct.summing_junction(inputs=ins, output='v', name='tsum')
    gain = ct.ss([], [], [], [[1.5]], inputs=['v'], outputs=['f'],
                 name='gain')
    mat = nfb.Block(None, mat_output, inputs=['q', 'dq'],
                    outputs=['m0', 'm1'],
                    params={'G': np.array([[1.0, 0.5], [-0.25, 2.0]]),
                            'scale': 1.0},
                    constants={'perm': np.array([1, 0])}, name='mat')
    dist = gate()
    filt = ct.ss([[-3.0]], [[3.0]], [[1.0]], [[0.0]], inputs=['e'],
                 outputs=['ef'], name='filt')
    if nested:
        inner = ct.interconnect([err, derr, ctrl],
                                inplist=['r', 'q', 'dr', 'dq'],
                                inputs=['r', 'q', 'dr', 'dq'],
                                outlist=['u', 'e'], outputs=['u', 'e'],
                                name='inner')
        parts = [ref, plant, inner, tsum, gain, dist, mat, filt]
    else:
        parts = [ref, plant, err, derr, ctrl, tsum, gain, dist, mat, filt]
    names = ['q', 'dq', 'u', 'f', 'm0', 'm1', 'ef', 'r2']
    with warnings.catch_warnings():     # the unused reference outputs
        warnings.simplefilter('ignore', UserWarning)
        return ct.interconnect(parts, inplist=['w'] if external else [],
                               inputs=['w'] if external else [],
                               outlist=names, outputs=names, name='loop')


@pytest.fixture(scope='module', autouse=True)
def _cache(tmp_path_factory):
    old = os.environ.get('NFBLOCKS_CACHE_DIR')
    os.environ['NFBLOCKS_CACHE_DIR'] = str(tmp_path_factory.mktemp('compiled'))
    yield
    if old is None:
        os.environ.pop('NFBLOCKS_CACHE_DIR', None)
    else:
        os.environ['NFBLOCKS_CACHE_DIR'] = old


# --- helpers -----------------------------------------------------------------

def rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def ufun_of(tgrid, U):
    """simulation.py's interpolation of the external inputs."""
    def ufun(t):
        idx = min(max(np.searchsorted(tgrid, t, side='left'), 1),
                  tgrid.size - 1)
        w = (t - tgrid[idx - 1]) / (tgrid[idx] - tgrid[idx - 1])
        return U[:, idx - 1] * (1 - w) + U[:, idx] * w
    return ufun


def segments(tf, bps):
    edges = [0.0] + [b for b in bps if 0.0 < b < tf] + [tf]
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        last = k == len(edges) - 2
        yield a, b, (float(np.nextafter(b, a)) if not last else math.inf)


def integrate_compiled(be, x0, tf, bps, method, grid):
    """simulation.py's segment loop over the compiled backend."""
    x, out, nfev = np.array(x0, dtype=float), [], 0
    for a, b, tcap in segments(tf, bps):
        te = grid[(grid >= a) & (grid <= b)]
        te = np.union1d(te, [b])
        Y, nf, ok, msg, reached = be.integrate(a, b, x, te, tcap, method,
                                               1e-7, 1e-9, math.inf)
        assert ok, msg
        assert reached == b
        nfev += nf
        out.append(Y)
        x = Y[:, -1]
    return np.hstack(out), nfev


def integrate_scipy(rhs, ufun, x0, tf, bps, method, grid):
    x, out, nfev = np.array(x0, dtype=float), [], 0
    for a, b, tcap in segments(tf, bps):
        te = np.union1d(grid[(grid >= a) & (grid <= b)], [b])

        def fun(t, x):
            t = min(t, tcap)
            return rhs(t, x, ufun(t))
        sol = scipy.integrate.solve_ivp(fun, (a, b), x, t_eval=te,
                                        method=method, rtol=1e-7, atol=1e-9)
        assert sol.success
        nfev += sol.nfev
        out.append(sol.y)
        x = sol.y[:, -1]
    return np.hstack(out), nfev


PARAMS = {'Kp': 33.0, 'Kd': 4.5, 'G': [[0.5, -1.0], [2.0, 0.25]],
          'amp': 0.8, 'level': -2.0, 'k3': 1.5}


# --- evaluation --------------------------------------------------------------

@pytest.mark.parametrize('nested', [False, True])
@pytest.mark.parametrize('external', [False, True])
@pytest.mark.parametrize('params', [None, PARAMS])
def test_rhs_and_outputs_equal_python_control(nested, external, params,
                                              rng):
    loop = make_loop(nested=nested, external=external)
    be = compiled.CompiledBackend(loop)
    assert be.name == 'compiled-inline'
    be.prepare(params, None, None)
    loop._update_params(params)
    for t in (0.0, 0.2, 0.5, 0.9):
        x = rng.standard_normal(loop.nstates)
        u = rng.standard_normal(loop.ninputs)
        assert rel(be.rhs(t, x, u), loop._rhs(t, x, u)) < 1e-12
        assert rel(be.output(t, x, u), loop._out(t, x, u)) < 1e-12
    times = np.array([0.1, 0.4, 0.8])
    X = rng.standard_normal((loop.nstates, 3))
    U = rng.standard_normal((loop.ninputs, 3))
    Y = be.outputs(times, X, U)
    ref = np.column_stack([loop._out(t, X[:, k], U[:, k])
                           for k, t in enumerate(times)])
    assert Y.shape == (loop.noutputs, 3)
    assert rel(Y, ref) < 1e-12


def test_interconnect_params_merge_as_python_control(rng):
    """Params of nested interconnects and of the call merge as
    InterconnectedSystem._update_params merges them."""
    inner = ct.interconnect(
        [ct.summing_junction(inputs=['r', '-q'], output='e', name='err'),
         ct.summing_junction(inputs=['dr', '-dq'], output='de',
                             name='derr'), pid()],
        inplist=['r', 'q', 'dr', 'dq'], inputs=['r', 'q', 'dr', 'dq'],
        outlist=['u'], outputs=['u'], name='inner',
        params={'Kd': 3.0, 'Ki': 7.0})
    loop = ct.interconnect(
        [sine(), oscillator(), inner,
         ct.ss([], [], [], [[1.5]], inputs=['u'], outputs=['f'],
               name='gain')],
        outlist=['q', 'u', 'r2'], outputs=['q', 'u', 'r2'], name='loop',
        params={'Kd': 5.0, 'm': 2.0})
    be = compiled.CompiledBackend(loop)
    for params in (None, {'Ki': 1.0}, {'Kd': 9.0, 'c': 0.1}):
        be.prepare(params, None, None)
        loop._update_params(params)
        x = rng.standard_normal(loop.nstates)
        assert rel(be.rhs(0.3, x, []), loop._rhs(0.3, x, [])) < 1e-12
        assert rel(be.output(0.3, x, []), loop._out(0.3, x, [])) < 1e-12


def test_generated_module_bakes_constants_and_views_params():
    cl = compiled.compile_loop(make_loop())
    src = cl.source
    assert 'W[5] = W[0] - W[3]' in src or ' - W[' in src  # a junction
    assert '_const_array(' in src and "'<i8'" in src     # perm is baked
    assert re.search(r'_view\(a, \d+, \(2, 2\)\)', src)    # G is a view
    assert 'BlockParams' in src
    assert cl.rhs_address == cl.module.rhs.address
    args = cl.pack(PARAMS)
    got = cl.param_tuples(args)
    assert got['inner.pid']['Kp'] == 33.0
    np.testing.assert_array_equal(got['mat']['G'], PARAMS['G'])
    np.testing.assert_array_equal(got['ref']['amp'], [0.8, 0.8])


# --- integration -------------------------------------------------------------

@pytest.mark.parametrize('method', ['RK45', 'DOP853'])
def test_integration_equals_solve_ivp(method):
    """Same rhs, same segments and tcap: CyRK equals scipy's solve_ivp.

    The external input is a ramp whose only kink is at a breakpoint (the
    segments restart there): a kink inside a segment leaves both solvers
    at their own accuracy there and they then agree only to that."""
    loop = make_loop(nested=True, external=True)
    be = compiled.CompiledBackend(loop)
    bps = (0.35, 0.7)
    tgrid = np.array([0.0, 0.35, 1.0])
    U = np.array([[0.0, 0.7, -0.3]])
    be.prepare(PARAMS, tgrid, U)
    ufun = ufun_of(tgrid, U)
    grid = np.linspace(0.0, 1.0, 41)
    x0 = [0.3, 0.0, 0.0, 0.1]
    X, nfev = integrate_compiled(be, x0, 1.0, bps, method, grid)
    Xs, nfev_s = integrate_scipy(be.rhs, ufun, x0, 1.0, bps, method, grid)
    assert rel(X, Xs) < 1e-9
    assert nfev == nfev_s
    # and python-control's own rhs (the interconnect) gives the same
    loop._update_params(PARAMS)
    Xp, _ = integrate_scipy(loop._rhs, ufun, x0, 1.0, bps, method, grid)
    assert rel(X, Xp) < 1e-9
    # the gate switched on at 0.35 exactly: tcap kept it off before
    be2 = compiled.CompiledBackend(loop)
    be2.prepare(PARAMS, tgrid, U)
    Y1, *_ = be2.integrate(0.0, 0.35, np.array(x0), np.array([0.35]),
                           math.inf, method, 1e-7, 1e-9, math.inf)
    assert rel(Y1[:, -1], X[:, np.flatnonzero(
        np.union1d(grid[grid <= 0.35], [0.35]) == 0.35)[0]]) > 1e-9


@pytest.mark.parametrize('method', compiled.METHODS)
def test_every_method_runs(method):
    be = compiled.CompiledBackend(make_loop(external=False))
    be.prepare(None, None, None)
    te = np.linspace(0.0, 0.3, 4)
    atol = np.full(4, 1e-9)
    Y, nfev, ok, msg, reached = be.integrate(
        0.0, 0.3, np.array([0.3, 0.0, 0.0, 0.0]), te, math.inf, method,
        1e-7, atol, 0.05)
    assert ok, msg
    assert Y.shape == (4, 4) and reached == 0.3 and nfev > 0
    ref = scipy.integrate.solve_ivp(
        lambda t, x: be.rhs(t, x, []), (0.0, 0.3), [0.3, 0, 0, 0],
        t_eval=te, method='DOP853', rtol=1e-11, atol=1e-13)
    assert rel(Y, ref.y) < 1e-5


def test_a_kernel_exception_fails_the_integration():
    be = compiled.CompiledBackend(make_loop(external=False))
    be.prepare({'m': 0.0}, None, None)        # the plant divides by m
    Y, nfev, ok, msg, reached = be.integrate(
        0.0, 1.0, np.zeros(4), np.array([1.0]), math.inf, 'RK45', 1e-7,
        1e-9, math.inf)
    assert not ok and 'raised an exception' in msg
    assert 0.0 <= reached <= 1.0
    with pytest.raises(ZeroDivisionError):
        be.rhs(0.0, np.zeros(4), [])


def test_bad_arguments():
    be = compiled.CompiledBackend(make_loop(external=False))
    x0 = np.zeros(4)
    with pytest.raises(ValueError, match='method'):
        be.integrate(0, 1, x0, [1.0], math.inf, 'Euler', 1e-7, 1e-9, 1.0)
    with pytest.raises(ValueError, match='b must be > a'):
        be.integrate(1, 1, x0, [1.0], math.inf, 'RK45', 1e-7, 1e-9, 1.0)
    with pytest.raises(ValueError, match='atol'):
        be.integrate(0, 1, x0, [1.0], math.inf, 'RK45', 1e-7, [1e-9] * 3,
                     1.0)
    with pytest.raises(ValueError, match='x0'):
        be.integrate(0, 1, x0[:3], [1.0], math.inf, 'RK45', 1e-7, 1e-9, 1.0)


def test_simulate_compiled_equals_scheduled():
    """Through the front end: the same loop, input and params."""
    loop = make_loop(nested=True, external=True)
    T = np.linspace(0.0, 1.0, 11)
    U = 0.1 * T                 # a straight ramp: no kink inside a segment
    try:
        rc = nfb.simulate(loop, T, U=U, params=PARAMS, backend='compiled')
    except TypeError as exc:                    # pragma: no cover
        pytest.skip(f"simulate has no backend selection ({exc})")
    rs = nfb.simulate(loop, T, U=U, params=PARAMS, backend='scheduled')
    assert rc.backend == 'compiled' and rs.backend == 'scheduled'
    assert rel(rc.states, rs.states) < 1e-9
    assert rel(rc.outputs, rs.outputs) < 1e-9
    assert rc.nfev == rs.nfev


# --- params between runs -----------------------------------------------------

def test_params_between_runs_compile_once():
    loop = make_loop(external=False)
    be = compiled.CompiledBackend(loop)
    count = compiled.COMPILE_COUNT
    grid = np.linspace(0.0, 1.0, 21)
    runs = []
    for params in ({'Kp': 20.0}, {'Kp': 45.0, 'omega': 3.0}):
        be.prepare(params, None, None)
        runs.append(integrate_compiled(be, [0.3, 0, 0, 0], 1.0, (0.35, 0.7),
                                       'RK45', grid)[0])
    assert compiled.COMPILE_COUNT == count       # no compilation
    assert rel(runs[0], runs[1]) > 1e-3          # the params did change it
    # equal to a loop rebuilt with those values as its defaults
    ref = sine()
    ref.params['omega'] = 3.0
    rebuilt = ct.interconnect(
        [s if s.name != 'pid' else pid(Kp=45.0) for s in
         make_loop(external=False, nested=False).syslist],
        outlist=list(loop.output_labels), outputs=list(loop.output_labels),
        name='rebuilt')
    be2 = compiled.CompiledBackend(rebuilt)
    be2.prepare({'omega': 3.0}, None, None)
    X2, _ = integrate_compiled(be2, [0.3, 0, 0, 0], 1.0, (0.35, 0.7),
                               'RK45', grid)
    assert rel(runs[1], X2) < 1e-12


# --- what compiles and what does not -----------------------------------------

def test_nonlinear_iosystem_leaf_is_not_compilable():
    loop = make_loop(external=False)
    odd = ct.nlsys(None, lambda t, x, u, p: 2.0 * u, inputs=['q'],
                   outputs=['q2'], name='doubler')
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UserWarning)
        bigger = ct.interconnect([*loop.syslist, odd], outlist=['q2'],
                                 outputs=['q2'], name='bigger')
    with pytest.raises(compiled.NotCompilable, match="'doubler'"):
        compiled.CompiledBackend(bigger)


def bad_output(t, x, u, p, y):
    y[0] = len([object()]) * p.gain * u[0]    # numba refuses object()


def test_block_numba_refuses_is_not_compilable():
    bad = nfb.Block(None, bad_output, inputs=['q'], outputs=['b'],
                    params={'gain': 1.0}, name='badblock')
    loop = make_loop(external=False)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UserWarning)
        bigger = ct.interconnect([*loop.syslist, bad], outlist=['b'],
                                 outputs=['b'], name='bigger')
    with pytest.raises(compiled.NotCompilable, match="'badblock'.*numba"):
        compiled.compile_loop(bigger)


def test_user_pid_block_compiles_and_caches_on_disk():
    cl = compiled.compile_loop(make_loop(nested=False))
    assert cl.cache.startswith('disk'), cl.cache
    assert cl.path and os.path.exists(cl.path)
    assert ('pid', 'output') in cl.schedule and ('pid', 'update') in \
        cl.schedule


def test_closure_kernels_compile_in_memory(rng):
    gain = 3.0

    def scaled(t, x, u, p, y):                 # a closure: not importable
        y[0] = gain * p.k * u[0]

    blk = nfb.Block(None, scaled, inputs=['q'], outputs=['s'],
                    params={'k': 2.0}, name='scaled')
    loop = make_loop(external=False)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UserWarning)
        bigger = ct.interconnect([*loop.syslist, blk], outlist=['s', 'q'],
                                 outputs=['s', 'q'], name='bigger')
    be = compiled.CompiledBackend(bigger)
    assert be.cache.startswith('memory') and 'closure' in be.cache
    x = rng.standard_normal(bigger.nstates)
    bigger._update_params(None)
    assert rel(be.output(0.2, x, []), bigger._out(0.2, x, [])) < 1e-12


# --- disk cache in a new process ---------------------------------------------

SCRIPT = textwrap.dedent("""
    import json, sys, time, math, warnings
    warnings.simplefilter('ignore')
    sys.path.insert(0, {root!r})
    import numpy as np
    import tests.test_compiled as T
    from nfblocks.engine import compiled
    loop = T.make_loop()
    t0 = time.perf_counter()
    be = compiled.CompiledBackend(loop)
    be.prepare(T.PARAMS, np.array([0.0, 1.0]), np.array([[0.0, 1.0]]))
    X, nfev = T.integrate_compiled(be, [0.3, 0, 0, 0], 1.0, (0.35, 0.7),
                                   'RK45', np.linspace(0, 1, 11))
    Y = be.outputs(np.array([0.5]), X[:, :1], np.zeros((1, 1)))
    t1 = time.perf_counter()
    mod = be.loop.module
    kernels = [getattr(mod, k) for k in dir(mod) if k.startswith('K')]
    print(json.dumps(dict(
        cache=be.cache, seconds=t1 - t0, cfunc_hits=mod.rhs.cache_hits,
        misses=sum(sum(f.stats.cache_misses.values())
                   for f in (mod.outputs_all, mod.rhs_impl)),
        kernel_overloads=sum(len(k.overloads) for k in kernels),
        x=X[:, -1].tolist())))
""")


def test_warm_cache_in_a_new_process_compiles_nothing(tmp_path):
    import json
    env = dict(os.environ, NFBLOCKS_CACHE_DIR=str(tmp_path))
    script = SCRIPT.format(root=ROOT)
    runs = []
    for _ in range(2):
        proc = subprocess.run([sys.executable, '-c', script], env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    cold, warm = runs
    assert cold['cache'] == 'disk (new)'
    assert warm['cache'] == 'disk (warm)'
    assert warm['cfunc_hits'] == 1 and warm['misses'] == 0
    assert warm['kernel_overloads'] == 0      # no kernel compiled at all
    assert cold['kernel_overloads'] > 0
    assert warm['x'] == cold['x']
    assert warm['seconds'] < cold['seconds']


def test_view_intrinsic_is_the_slice_reshaped_and_writes_through():
    """``_view(a, off, shape)`` (what the generated modules use for array
    params and states) equals ``a[off:off+prod(shape)].reshape(shape)`` and
    shares ``a``'s memory."""
    view = compiled._view

    @numba.njit
    def get(a, off):
        v = view(a, off, (2, 3))
        v[1, 2] = -1.0
        return v.copy()

    a = np.arange(10.0)
    expect = a[3:9].reshape(2, 3).copy()
    expect[1, 2] = -1.0
    np.testing.assert_array_equal(get(a, 3), expect)
    assert a[8] == -1.0                       # written through to a
