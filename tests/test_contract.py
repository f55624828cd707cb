"""The block contract: every bundled block is a Block whose kernels, params,
Jacobian and pickling work as declared; no consumer outside blocks/ reads
anything else; every backend gives the same states."""

import pathlib
import pickle
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest
import control as ct

import nfblocks as nfb
from nfblocks.blocks._block import Block, jit_kernels
from nfblocks.engine.jacobian import _numerical_jacobian, FD_STEP
import nfblocks.paper.scenarios as sc

ROOT = pathlib.Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------
# every bundled block, with params changed from their defaults
# ---------------------------------------------------------------------------

XF = [[-35, -15, 30, 75, 100], [10, 20, 75, 110, 170]]


def _bundled():
    arm = nfb.TwoLinkArm()
    fr = nfb.TwoLinkArm(friction=nfb.Friction(viscous=0.4, coulomb=0.8,
                                              smoothing=0.1))
    return {
        'plant': (nfb.arm_plant(arm), {'masses': [1.3, 0.7]}),
        'plant_friction': (nfb.arm_plant(fr), {'viscous': [0.2, 0.5]}),
        'plant_3link': (nfb.arm_plant(nfb.ThreeLinkArm()),
                        {'masses': [1.1, 0.9, 0.6]}),
        'plant_schedule': (nfb.arm_plant(arm, schedule=[
            (0.5, arm.replace(m2=0.8))]), {'g': 9.0}),
        'ctpd': (nfb.ctpd_controller(arm), {'Kp': 250.0, 'Kv': [15, 25],
                                            'masses_hat': [1.2, 0.9]}),
        'sinusoid': (nfb.sinusoid_reference(), {'qd_omega': [2.0, 0.5]}),
        'quintic': (nfb.quintic_reference([0, 0], [1, 2], 0, 2), {}),
        'error': (nfb.filtered_error(), {'Lambda': [[4, 1], [1, 6]]}),
        'robust_linear': (nfb.robust_term('linear', 300.0),
                          {'robust_gain': 120.0}),
        'robust_tanh': (nfb.robust_term('tanh', 50.0),
                        {'robust_gain': [30, 60], 'robust_width': 0.2}),
        'torque': (nfb.torque_sum(20.0), {'Kv': [[18, 2], [2, 25]]}),
        'torque_norobust': (nfb.torque_sum(20.0, robust=False),
                            {'Kv': 30.0}),
        'disturbance': (nfb.disturbance(nfb.Window(
            nfb.Constant(10.0) + nfb.Sinusoid(5.0, 18 * np.pi), 0.2, 0.8)),
            {}),
        'nfn_ideal': (nfb.nfn_estimator(XF, [1.8, 1.5], modification=None),
                      {'Df': [2.2, 0.9]}),
        'nfn_hopping': (nfb.nfn_estimator(XF, [1.8, 1.5], bound=1.0,
                                          kappa=10.0),
                        {'Df': [2.2, 0.9], 'kappa': 30.0}),
        'nn': (nfb.nn_estimator(), {'F': [40.0, 70.0]}),
        'saturation': (nfb.blocks.saturation.torque_saturation([10.0, 5.0]),
                       {'limits': [0.6, 0.3]}),
        'saturation_smooth': (nfb.blocks.saturation.torque_saturation(
            [10.0, 5.0], smooth=1.0), {'limits': [0.6, 0.5], 'smooth': 0.2}),
    }


BUNDLED = _bundled()


def _point(block, rng):
    x = rng.uniform(-1, 1, block.nstates)
    u = rng.uniform(-1, 1, block.ninputs)
    return 0.3, x, u


@pytest.mark.parametrize('key', sorted(BUNDLED))
def test_bundled_block_is_a_block_and_kernels_match(key):
    block, params = BUNDLED[key]
    assert isinstance(block, Block)
    rng = np.random.default_rng(1)
    t, x, u = _point(block, rng)
    jit = jit_kernels(block)
    assert jit.compiled, jit.reason
    p = block.param_tuple(params)
    upd, out = jit.update, jit.output
    # kernel (jitted) == python-control's evaluation with the same params
    if block.nstates:
        dx = np.empty(block.nstates)
        upd(t, x, u, p, dx)
        np.testing.assert_allclose(dx, block.dynamics(t, x, u, params),
                                   rtol=1e-12, atol=1e-12)
    y = np.empty(block.noutputs)
    (out or (lambda t, x, u, p, y: y.__setitem__(slice(None), x)))(
        t, x, u, p, y)
    np.testing.assert_allclose(y, block.output(t, x, u, params), rtol=1e-12,
                               atol=1e-12)


@pytest.mark.parametrize('key', sorted(BUNDLED))
def test_bundled_jacobian_equals_central_differences(key):
    block, params = BUNDLED[key]
    assert block.has_jacobian
    rng = np.random.default_rng(2)
    t, x, u = _point(block, rng)
    block._update_params(params)
    try:
        got = block.jacobian(t, x, u, params)
        want = _numerical_jacobian(block, t, x, u, FD_STEP)
    finally:
        block._update_params(None)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize('key', sorted(BUNDLED))
def test_params_change_the_result_as_declared(key):
    block, params = BUNDLED[key]
    if not params:
        pytest.skip('no params to change')
    rng = np.random.default_rng(3)
    t, x, u = _point(block, rng)
    base = block.output(t, x, u) if block.noutputs else None
    moved = block.output(t, x, u, params)
    if block.nstates:
        base = np.concatenate([base, block.dynamics(t, x, u)])
        moved = np.concatenate([moved, block.dynamics(t, x, u, params)])
    assert not np.allclose(base, moved), 'params had no effect'


@pytest.mark.parametrize('key', sorted(BUNDLED))
def test_bundled_block_pickles(key):
    block, params = BUNDLED[key]
    copy = pickle.loads(pickle.dumps(block))
    rng = np.random.default_rng(4)
    t, x, u = _point(block, rng)
    np.testing.assert_array_equal(copy.output(t, x, u, params),
                                  block.output(t, x, u, params))
    assert copy.params.keys() == block.params.keys()


def test_bad_param_values_are_refused_with_the_name():
    err = nfb.filtered_error()
    with pytest.raises(ValueError, match='Lambda'):
        err.output(0, [], np.zeros(10), {'Lambda': -5.0})
    torque = nfb.torque_sum()
    with pytest.raises(TypeError, match='Kv'):
        torque.output(0, [], np.zeros(6), {'Kv': True})
    with pytest.raises(ValueError, match='Kv'):
        torque.output(0, [], np.zeros(6), {'Kv': [1.0, 2.0, 3.0]})


# ---------------------------------------------------------------------------
# consumers read only the contract
# ---------------------------------------------------------------------------

_UNDECLARED = ('model', 'model_at', 'Kv', 'Kp', 'Lambda', 'kind', 'sinusoid',
               'gain', 'signal', 'trajectory', 'output_and_update', 'width',
               'x0', 'breakpoints', 'max_step', 'jacobian')


def test_no_consumer_sniffs_block_attributes_or_labels():
    """Outside blocks/, no getattr/hasattr of a block attribute the contract
    does not declare (nor of declared ones by sniffing), and no search for a
    block by a signal label such as 'fhat[0]'."""
    bad = []
    sniff = re.compile(r"(getattr|hasattr)\([^,()]+,\s*'(%s)'"
                       % '|'.join(_UNDECLARED))
    label = re.compile(r"'(fhat|tau_d|r|x|q|tau)\[0\]'\s+in\s+")
    for path in (ROOT / 'nfblocks').rglob('*.py'):
        rel = path.relative_to(ROOT / 'nfblocks').as_posix()
        if rel.startswith('blocks/'):
            continue
        for no, line in enumerate(path.read_text().splitlines(), 1):
            if sniff.search(line) or label.search(line):
                bad.append(f'{rel}:{no}: {line.strip()}')
    assert not bad, '\n'.join(bad)


# ---------------------------------------------------------------------------
# backends
# ---------------------------------------------------------------------------

def _three_link_loop():
    arm = nfb.ThreeLinkArm()
    centres = [[-40, -10, 20, 60, 100]] * 3
    return nfb.closed_loop(nfb.arm_plant(arm),
                           nfb.nfn_estimator(centres, 1.5, modification=None),
                           name='three_link')


def _friction_loop():
    arm = nfb.TwoLinkArm(friction=nfb.Friction(viscous=0.5, coulomb=1.0,
                                               smoothing=0.05))
    return nfb.closed_loop(nfb.arm_plant(arm),
                           nfb.ctpd_controller(nfb.TwoLinkArm()),
                           disturbance=nfb.constant_disturbance(5.0),
                           name='friction')


LOOPS = {
    'scenario1_nfn': lambda: sc.build(1, 'nfn', T=3.0).system,
    'scenario3_ctpd': lambda: sc.build(3, 'ctpd', T=6.0).system,
    'scenario4_nfn': lambda: sc.build(4, 'nfn', T=11.0).system,
    'three_link_nfn': _three_link_loop,
    'friction_ctpd': _friction_loop,
}
HORIZON = {'scenario1_nfn': 3.0, 'scenario3_ctpd': 6.0,
           'scenario4_nfn': 11.0, 'three_link_nfn': 2.0, 'friction_ctpd': 2.0}


def _close(a, b, rtol=1e-9):
    scale = max(np.abs(a).max(), 1.0)
    assert np.abs(a - b).max() <= rtol * scale, np.abs(a - b).max() / scale


@pytest.mark.parametrize('key', sorted(LOOPS))
def test_every_backend_gives_the_same_states(key):
    loop = LOOPS[key]()
    T = HORIZON[key]
    runs = {be: nfb.simulate(loop, T, backend=be)
            for be in ('compiled', 'scheduled', 'python-control')}
    for be, r in runs.items():
        assert r.backend == be and r.nfev > 0 and r.wall_time > 0
    _close(runs['compiled'].states, runs['scheduled'].states)
    _close(runs['python-control'].states, runs['scheduled'].states)
    _close(runs['compiled'].outputs, runs['scheduled'].outputs)


def test_auto_compiles_and_says_why_when_it_cannot():
    loop = sc.build(1, 'nfn', T=1.0).system
    assert nfb.simulate(loop, 0.5).backend == 'compiled'
    plain = ct.nlsys(lambda t, x, u, p: -x + u[0], None, inputs=['tau[0]'],
                     states=['y'], outputs=['y'], name='foreign')
    other = ct.interconnect([plain, nfb.Block(
        None, _gain_output, inputs=['y'], outputs=['tau[0]'],
        params={'k': 2.0}, name='gain')], outlist=['y'], name='mixed')
    with pytest.warns(nfb.BackendNotice, match="foreign"):
        resp = nfb.simulate(other, np.linspace(0, 1, 11), initial_state=[1.0])
    assert resp.backend == 'scheduled'
    np.testing.assert_allclose(resp.outputs[0, -1], np.exp(-3.0), rtol=1e-6)


def _gain_output(t, x, u, p, y):
    y[0] = -p.k * u[0]


class _Outside(Block):
    """A user's block whose kernels call Python objects numba cannot
    compile, declared as such (as the FMU block declares it)."""

    compilable = False


def test_a_block_declared_not_compilable_runs_its_python_kernels(monkeypatch):
    from nfblocks.blocks import _block

    def no_numba(*args, **kwargs):
        raise AssertionError('numba was tried on a block declared not compilable')
    monkeypatch.setattr(_block, 'jit_kernels', no_numba)
    monkeypatch.setattr(_block, '_njit', no_numba)
    calls, gains = [], {'k': 2.0}      # a list and a dict: Python only

    def upd(t, x, u, p, dx):
        dx[0] = -x[0] + u[0]

    def out(t, x, u, p, y):
        calls.append(t)
        y[0] = gains['k'] * x[0]
    blk = _Outside(upd, out, inputs=['u'], outputs=['y'], states=['x'],
                   x0=[1.0], name='outside')
    t = np.linspace(0, 1, 11)
    with warnings.catch_warnings():
        warnings.simplefilter('error', nfb.BackendNotice)
        resp = nfb.simulate(blk, t, 0.0, rtol=1e-10, atol=1e-12)
    assert resp.backend == 'scheduled' and len(calls) >= t.size
    np.testing.assert_allclose(resp.outputs, 2.0 * np.exp(-t), rtol=1e-7)
    for backend in ('compiled', 'compiled-inline'):
        with pytest.raises(ValueError, match=r"block 'outside' cannot be "
                           r"compiled: its class _Outside declares "
                           r"compilable = False"):
            nfb.simulate(blk, t, 0.0, backend=backend)


def test_params_between_compiled_runs_compile_once_and_equal_rebuilding():
    from nfblocks.engine import compiled
    loop = sc.build(1, 'nfn', T=2.0).system
    a = nfb.simulate(loop, 2.0, backend='compiled')
    count = compiled.COMPILE_COUNT
    b = nfb.simulate(loop, 2.0, backend='compiled', params={'Kv': 35.0})
    assert compiled.COMPILE_COUNT == count
    assert not np.allclose(a.states, b.states)
    arm = nfb.TwoLinkArm()
    rebuilt = nfb.closed_loop(nfb.arm_plant(arm), [
        s for s in loop.syslist if s.name == 'nfn'][0], Kv=35.0)
    c = nfb.simulate(rebuilt, 2.0, backend='scheduled')
    _close(b.states, c.states)


def test_paper_loops_pickle_and_run_in_a_subprocess(tmp_path):
    loop = sc.build(4, 'nfn', T=11.0).system
    blob = pickle.dumps(loop)
    copy = pickle.loads(blob)
    local = nfb.simulate(copy, 11.0, backend='scheduled')
    _close(local.states, nfb.simulate(loop, 11.0,
                                      backend='scheduled').states, 1e-12)
    path = tmp_path / 'loop.pkl'
    path.write_bytes(blob)
    out = tmp_path / 'states.npy'
    code = (f"import pickle, numpy as np, nfblocks as nfb\n"
            f"loop = pickle.load(open({str(path)!r}, 'rb'))\n"
            f"r = nfb.simulate(loop, 11.0, backend='scheduled')\n"
            f"np.save({str(out)!r}, r.states)\n")
    subprocess.run([sys.executable, '-c', code], check=True)
    np.testing.assert_array_equal(np.load(out), local.states)


def test_all_paper_loops_pickle():
    for k, ctrls in sc.CONTROLLERS.items():
        for c in ctrls:
            loop = sc.build(k, c, T=1.0).system
            copy = pickle.loads(pickle.dumps(loop))
            x = np.linspace(-0.5, 0.5, loop.nstates)
            np.testing.assert_array_equal(copy._rhs(0.3, x, np.zeros(
                loop.ninputs)), loop._rhs(0.3, x, np.zeros(loop.ninputs)))


# ---------------------------------------------------------------------------
# a user's own blocks get everything a bundled block gets
# ---------------------------------------------------------------------------

def _own():
    sys.path.insert(0, str(ROOT / 'examples'))
    try:
        import own_blocks
    finally:
        sys.path.pop(0)
    return own_blocks


def test_user_pid_block_compiles_linearizes_and_sweeps():
    own = _own()
    pid_loop, smc_loop = own.loops()
    runs = {be: nfb.simulate(pid_loop, 3.0, backend=be)
            for be in ('compiled', 'scheduled', 'python-control')}
    assert runs['compiled'].backend == 'compiled'
    _close(runs['compiled'].states, runs['scheduled'].states)
    _close(runs['python-control'].states, runs['scheduled'].states)
    lin = nfb.linearize_along(pid_loop, runs['scheduled'],
                              times=[0.5, 1.5, 2.5])
    assert lin.method == 'analytic'
    num = nfb.linearize_along(pid_loop, runs['scheduled'],
                              times=[0.5, 1.5, 2.5], method='numerical')
    np.testing.assert_allclose(lin.A, num.A, rtol=1e-6, atol=1e-6)
    # a sweep through params: one loop, the result as rebuilding gives it
    for kp in (60.0, 300.0):
        swept = nfb.simulate(pid_loop, 3.0, params={'Kp': kp})
        rebuilt = nfb.closed_loop(nfb.arm_plant(nfb.TwoLinkArm()),
                                  own.pid(Kp=kp))
        _close(swept.states, nfb.simulate(rebuilt, 3.0,
                                          backend='scheduled').states)
    r = nfb.simulate(smc_loop, 2.0, backend='compiled')
    assert r.backend == 'compiled'
    # the sliding-mode term has a kink (|r| = phi) inside the segments, where
    # the two implementations of RK45 pick their steps from error estimates
    # summed in another order: they agree to the solver's accuracy there
    # (rtol 1e-7 per step), not to round-off as on smooth loops
    _close(r.states, nfb.simulate(smc_loop, 2.0, backend='scheduled').states,
           1e-5)
    pid_copy = pickle.loads(pickle.dumps(pid_loop))
    _close(nfb.simulate(pid_copy, 1.0).states,
           nfb.simulate(pid_loop, 1.0).states, 1e-12)


def test_closed_loop_takes_the_joint_count_from_the_plant():
    arm = nfb.ThreeLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm),
                           nfb.nfn_estimator([[-40, -10, 20, 60, 100]] * 3,
                                             1.5, modification=None),
                           robust='linear')
    assert 'v[2]' in loop.output_labels
    with pytest.raises(ValueError, match='robust has 2 joints.*plant has 3'):
        nfb.closed_loop(nfb.arm_plant(arm),
                        nfb.nfn_estimator([[-40, -10, 20, 60, 100]] * 3,
                                          1.5, modification=None),
                        robust=nfb.robust_term('linear', 300.0))


def test_simulate_takes_python_controls_keywords_and_order():
    arm = nfb.TwoLinkArm()
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    t = np.linspace(0, 1, 11)
    a = nfb.simulate(loop, t, 0.0, loop.x0, backend='scheduled')
    b = nfb.simulate(loop, timepts=t, inputs=0.0, initial_state=loop.x0,
                     backend='scheduled', solve_ivp_method='RK45')
    c = nfb.simulate(loop, T=t, U=[0.0, 0.0], X0=loop.x0,
                     backend='scheduled')
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.states, c.states)
    ref = ct.input_output_response(loop, t, 0.0, loop.x0,
                                   solve_ivp_kwargs={'rtol': 1e-7,
                                                     'atol': 1e-9})
    np.testing.assert_allclose(a.states, ref.states, rtol=1e-8, atol=1e-10)


def test_colliding_param_names_are_reported():
    """python-control merges a loop's params: two blocks declaring one name
    with different defaults would silently share one value."""
    from nfblocks.engine.simulation import ParamCollisionWarning, \
        param_collisions
    own = _own()
    arm = nfb.TwoLinkArm()
    pid = own.pid(Kp=50.0, name='pid')
    # a second block with a param of the same name and another default
    probe = nfb.Block(None, _kp_output, inputs=['e[0]'], outputs=['w[0]'],
                      params={'Kp': 80.0}, name='probe')
    loop = ct.interconnect(
        [nfb.arm_plant(arm), nfb.sinusoid_reference(), nfb.filtered_error(),
         pid, probe], inputs=['tau_d[0]', 'tau_d[1]'],
        inplist=['plant.tau_d[0]', 'plant.tau_d[1]'],
        outlist=['q[0]', 'w[0]'], check_unused=False, name='both')
    assert param_collisions(loop) == {'Kp': ['pid', 'probe']}
    with pytest.warns(ParamCollisionWarning, match="'Kp'"):
        nfb.simulate(loop, 0.1, backend='scheduled')
    # a collision of shapes is refused by the block's converter
    ctpd = nfb.ctpd_controller(arm, outputs=['w[0]', 'w[1]'], name='ctpd')
    bad = ct.interconnect(
        [nfb.arm_plant(arm), nfb.sinusoid_reference(), nfb.filtered_error(),
         own.pid(), ctpd], inputs=['tau_d[0]', 'tau_d[1]'],
        inplist=['plant.tau_d[0]', 'plant.tau_d[1]'],
        outlist=['q[0]', 'w[0]'], check_unused=False, name='bad')
    with pytest.warns(ParamCollisionWarning), \
            pytest.raises(ValueError, match="block 'pid': param 'Kp'"):
        nfb.simulate(bad, 0.1, backend='scheduled')
    for k, ctrls in sc.CONTROLLERS.items():
        for c in ctrls:
            assert param_collisions(sc.build(k, c, T=1.0).system) == {}


def _kp_output(t, x, u, p, y):
    y[0] = p.Kp * u[0]


def test_the_catalogue_is_generated_from_the_declarations():
    """docs/catalogue.md is the output of catalogue(), not written by hand:
    regenerate it with
    ``python -c "from nfblocks.blocks.catalogue import catalogue;
    open('docs/catalogue.md', 'w').write(catalogue())"``."""
    from nfblocks.blocks.catalogue import catalogue, describe
    text = catalogue()
    assert (ROOT / 'docs' / 'catalogue.md').read_text() == text
    for title, block in [('torque', nfb.torque_sum())]:
        part = describe(block, title)
        assert '`Kv`' in part and '(18)' in part
    own = _own()
    assert '`Kd`' in describe(own.pid())          # a user's block too


def test_kernels_from_code_without_a_file_compile():
    """Kernels typed at a prompt, in ``python -c`` or ``exec`` have no
    source file for numba's disk cache: they compile without it."""
    ns = {}
    exec("def out(t, x, u, p, y):\n    y[0] = p.k * u[0]\n", ns)
    blk = nfb.Block(None, ns['out'], inputs=['a'], outputs=['b'],
                    params={'k': 3.0}, name='typed')
    jit = jit_kernels(blk)
    assert jit.compiled, jit.reason
    assert blk.output(0.0, [], [2.0]).tolist() == [6.0]


def _lin_update(t, x, u, p, dx):
    dx[0] = -p.a * x[0] + u[0]


def _lin_jac_fd(t, x, u, p):
    # a user's Jacobian by central differences of its own update
    h = 1e-6
    dp, dm = np.empty(1), np.empty(1)
    _lin_update(t, x + h, u, p, dp)
    _lin_update(t, x - h, u, p, dm)
    return (((dp - dm) / (2 * h)).reshape(1, 1), np.ones((1, 1)),
            np.ones((1, 1)), np.zeros((1, 1)))


def test_a_user_block_declares_where_its_jacobian_comes_from():
    """jacobian_kind of a user's Block is what linearize_at reports: the
    same kernels declared 'central-difference' give a 'numerical'
    linearization, declared analytic an 'analytic' one."""
    for kind, label, method in (('central-difference', 'central-difference', 'numerical'),
                                ('analytic', 'jacobian', 'analytic')):
        blk = nfb.Block(_lin_update, None, inputs=['u'], outputs=['x'], states=['x'],
                        params={'a': 2.0}, jacobian=_lin_jac_fd, jacobian_kind=kind,
                        name='lag')
        lin = nfb.linearize_at(blk, [0.5], [0.0])
        assert lin.block_methods == {'lag': label} and lin.method == method
        np.testing.assert_allclose(lin.A, [[-2.0]], rtol=1e-8)
    with pytest.raises(ValueError, match='jacobian_kind'):
        nfb.Block(_lin_update, None, inputs=['u'], outputs=['x'], states=['x'],
                  jacobian=_lin_jac_fd, jacobian_kind='guessed')


def _decay_rate(t, x, u, p, dx):
    dx[0] = -p.rate * x[0]


def _state_out(t, x, u, p, y):
    y[0] = x[0]


@pytest.mark.parametrize('backend', ['scheduled', 'compiled',
                                     'python-control'])
def test_block_qualified_params_set_one_block_of_a_kind(backend):
    # two blocks of one kind read one plain 'rate'; 'b2.rate' is b2's alone
    # and wins over the plain name, on every backend
    b1, b2 = (nfb.Block(_decay_rate, _state_out, inputs=0,
                        outputs=[f'y{k}'], states=['x'],
                        params={'rate': 1.0}, x0=[1.0], name=f'b{k}')
              for k in (1, 2))
    loop = ct.interconnect([b1, b2], inplist=[], outlist=['b1.y1', 'b2.y2'],
                           outputs=['y1', 'y2'], name='two')
    t = np.linspace(0, 1, 6)
    r = nfb.simulate(loop, t, params={'rate': 0.5, 'b2.rate': 3.0},
                     backend=backend, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(r.outputs[0], np.exp(-0.5 * t), rtol=1e-7)
    np.testing.assert_allclose(r.outputs[1], np.exp(-3.0 * t), rtol=1e-7)
    with pytest.raises(ValueError, match=r"params \['b3.rate'\] are not "
                       r"params of any block of 'two'.*such as 'b1.rate'"):
        nfb.simulate(loop, t, params={'b3.rate': 1.0}, backend=backend)


def test_compiled_after_a_scheduled_run_with_params():
    # the compiled kernels' check compared them at the defaults with the
    # Python kernel at the last run's params: a user's block with params
    # run on the scheduled backend then refused to compile
    b = nfb.Block(_decay_rate, _state_out, inputs=0, outputs=['y'],
                  states=['x'], params={'rate': 1.0}, x0=[1.0], name='once')
    t = np.linspace(0, 1, 6)
    rs = nfb.simulate(b, t, params={'rate': 0.5}, backend='scheduled',
                      rtol=1e-10, atol=1e-12)
    rc = nfb.simulate(b, t, params={'rate': 0.5}, backend='compiled',
                      rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rc.outputs, rs.outputs, rtol=1e-8)
    np.testing.assert_allclose(rc.outputs[0], np.exp(-0.5 * t), rtol=1e-7)
