"""The compiled backend as a plan: compiled code per block kind, a loop as
data.  Its results equal the inlining generator's (``compiled-inline``) on
every bundled loop and a user's Block loop; a new arrangement of known
blocks compiles nothing; the cache is keyed by content; compiling is
announced; ``nfblocks cache`` shows and empties it."""

import importlib.util
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import control as ct

import nfblocks as nfb
import nfblocks.paper.scenarios as sc
from nfblocks.engine import kernelcode as kc
from nfblocks.engine.plan import PlanBackend, build_plan

from test_contract import LOOPS, HORIZON


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1.0)


def _pi_output(t, x, u, p, y):
    # a user's PI controller: tau = Kp e + Ki z (+ Kd de)
    n = y.size
    for i in range(n):
        y[i] = p.Kp * u[i] + p.Kd * u[n + i] + p.Ki * x[i]


def _pi_update(t, x, u, p, dx):
    for i in range(dx.size):
        dx[i] = u[i]


def _user_loop(Kp=400.0):
    arm = nfb.TwoLinkArm()
    pi = nfb.Block(_pi_update, _pi_output,
                   inputs=['e[0]', 'e[1]', 'de[0]', 'de[1]'],
                   outputs=['tau[0]', 'tau[1]'], states=['z[0]', 'z[1]'],
                   params={'Kp': Kp, 'Kd': 40.0, 'Ki': 50.0},
                   feedthrough=True, name='pi')
    err = nfb.filtered_error()
    ref = nfb.sinusoid_reference()
    plant = nfb.arm_plant(arm)
    # a summing junction too: tau reaches the plant through a StateSpace
    return ct.interconnect([plant, ref, err, pi], name='user_pi',
                           inplist=[], outlist=['e[0]', 'e[1]'])


PLAN_LOOPS = dict(LOOPS, user_pi=_user_loop)
PLAN_HORIZON = dict(HORIZON, user_pi=2.0)


@pytest.mark.parametrize('key', sorted(PLAN_LOOPS))
def test_plan_equals_the_inlined_module(key):
    loop = PLAN_LOOPS[key]()
    T = PLAN_HORIZON[key]
    plan = nfb.simulate(loop, T, backend='compiled')
    inline = nfb.simulate(loop, T, backend='compiled-inline')
    assert plan.backend == 'compiled'
    assert inline.backend == 'compiled-inline'
    assert _rel(plan.states, inline.states) <= 1e-9
    assert _rel(plan.outputs, inline.outputs) <= 1e-9
    assert plan.nfev == inline.nfev


def test_plan_rhs_and_outputs_equal_python_control():
    loop = sc.build(4, 'nfn', T=11.0).system
    be = PlanBackend(loop)
    rng = np.random.default_rng(3)
    x = rng.standard_normal(loop.nstates) * 0.2
    for t in (0.3, 10.5):                  # before and in the disturbance
        np.testing.assert_allclose(be.rhs(t, x, []), loop._rhs(t, x, []),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(be.output(t, x, []), loop._out(t, x, []),
                                   rtol=1e-12, atol=1e-12)


def test_a_statespace_junction_and_external_inputs_run_on_the_plan():
    # a sum block (StateSpace from interconnect) and an external input:
    # tau = fhat-free PD + an external torque offset w
    arm = nfb.TwoLinkArm()
    plant = nfb.arm_plant(arm, inputs=['u[0]', 'u[1]', 'tau_d[0]',
                                       'tau_d[1]'])
    ctpd = nfb.ctpd_controller(arm)
    junction = ct.summing_junction(inputs=['tau', 'w'], output='u',
                                   dimension=2, name='junction')
    ref = nfb.sinusoid_reference()
    loop = ct.interconnect([plant, ctpd, junction, ref], name='junction_loop',
                           inplist=['w[0]', 'w[1]'],
                           outlist=['q[0]', 'q[1]'])
    t = np.linspace(0, 1.0, 101)
    U = np.vstack([np.sin(3 * t), 0.5 * np.cos(2 * t)])
    plan = nfb.simulate(loop, t, U, backend='compiled')
    ref_run = nfb.simulate(loop, t, U, backend='scheduled')
    assert _rel(plan.states, ref_run.states) <= 1e-7
    assert _rel(plan.outputs, ref_run.outputs) <= 1e-7


def test_a_new_arrangement_of_known_blocks_compiles_nothing():
    first = sc.build(1, 'nfn', T=1.0).system
    nfb.simulate(first, 0.5, backend='compiled')
    arm = nfb.TwoLinkArm()
    robust = nfb.closed_loop(nfb.arm_plant(arm), nfb.nn_estimator(),
                             robust=nfb.robust_term('tanh', 100.0))
    nfb.simulate(robust, 0.5, backend='compiled')
    count = kc.COMPILED
    # other gains, another robust term, another NFN partition: new data
    other = nfb.closed_loop(
        nfb.arm_plant(arm),
        nfb.nfn_estimator([[-40, -10, 20, 60, 90, 120],
                           [0, 20, 70, 110, 160, 200]], [1.6, 1.4],
                          bound=2.0),
        Kv=12.0, Lambda=3.0, robust=nfb.robust_term('tanh', 40.0))
    be = PlanBackend(other)
    assert kc.COMPILED == count
    assert be.cache in ('disk (in process)', 'disk (warm)'), be.cache
    r = nfb.simulate(other, 0.5, backend='compiled')
    s = nfb.simulate(other, 0.5, backend='compiled-inline')
    assert _rel(r.states, s.states) <= 1e-9


def test_a_new_horizon_of_scenario_4_is_data():
    nfb.simulate(sc.build(4, 'nfn', T=11.0).system, 0.1, backend='compiled')
    count = kc.COMPILED
    loop = sc.build(4, 'nfn', T=12.5).system       # another disturbance table
    PlanBackend(loop)
    assert kc.COMPILED == count


def test_the_cache_key_holds_contents_not_paths(tmp_path):
    src = textwrap.dedent('''
        def k_out(t, x, u, p, y):
            y[0] = p.g * u[0]
    ''')
    keys = []
    for sub in ('env_a/site-packages', 'env_b/lib'):
        folder = tmp_path / sub
        folder.mkdir(parents=True)
        path = folder / 'nfb_user_kernels.py'
        path.write_text(src)
        spec = importlib.util.spec_from_file_location('nfb_user_kernels',
                                                      path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        block = nfb.Block(None, mod.k_out, inputs=['a'], outputs=['b'],
                          params={'g': 2.0}, name='g')
        fields = kc.Fields(block)
        key, _, _, why, _ = kc._lookup(mod.k_out, fields, 'output')
        assert why == ''
        keys.append(key)
    assert keys[0] == keys[1]
    # and a changed kernel is another key
    path.write_text(src.replace('p.g *', 'p.g + '))
    spec = importlib.util.spec_from_file_location('nfb_user_kernels', path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    block = nfb.Block(None, mod.k_out, inputs=['a'], outputs=['b'],
                      params={'g': 2.0}, name='g')
    key, *_ = kc._lookup(mod.k_out, kc.Fields(block), 'output')
    assert key != keys[0]


_SCRIPT = textwrap.dedent('''
    import numpy as np, nfblocks as nfb, control as ct
    from nfblocks.engine import kernelcode as kc

    def lag_update(t, x, u, p, dx):
        dx[0] = (u[0] - x[0]) / p.tc

    def lag_output(t, x, u, p, y):
        y[0] = x[0]

    def gain_output(t, x, u, p, y):
        y[0] = p.k * (1.0 - u[0])

    lag = nfb.Block(lag_update, lag_output, inputs=['u'], outputs=['y'],
                    states=['x'], params={'tc': 0.5}, feedthrough=False,
                    name='lag')
    ctrl = nfb.Block(None, gain_output, inputs=['y'], outputs=['u'],
                     params={'k': 3.0}, name='ctrl')
    loop = ct.interconnect([lag, ctrl], outlist=['y'], name='user')
    r = nfb.simulate(loop, 2.0, backend='compiled')
    be = loop._nfblocks_backends['compiled']
    # y -> 3/4 with time constant tc / 4
    exact = 0.75 * (1 - np.exp(-4 * r.time / 0.5))
    print(kc.COMPILED, be.cache, float(np.abs(r.outputs[0] - exact).max()))
''')


def test_a_user_block_in_a_script_is_cached_for_the_next_process(tmp_path):
    script = tmp_path / 'user_script.py'
    script.write_text(_SCRIPT)
    env = dict(os.environ, NFBLOCKS_CACHE_DIR=str(tmp_path / 'cache'))
    runs = []
    for _ in range(2):
        p = subprocess.run([sys.executable, str(script)], env=env,
                           capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stderr
        runs.append((p.stdout.split(), p.stderr))
    (n1, *c1, e1), err1 = runs[0]
    (n2, *c2, e2), err2 = runs[1]
    assert int(n1) == 3 and ' '.join(c1) == 'disk (new)'
    assert 'nfblocks: compiling 3 block kernels' in err1
    assert int(n2) == 0 and ' '.join(c2) == 'disk (warm)'
    assert 'compiling' not in err2
    assert float(e1) < 1e-6 and float(e2) < 1e-6


def test_a_closure_kernel_compiles_in_memory_once_per_process():
    scale = 2.5

    def out(t, x, u, p, y):
        y[0] = scale * p.k * x[0]

    def upd(t, x, u, p, dx):
        dx[0] = -x[0]

    blk = nfb.Block(upd, out, inputs=[], outputs=['y'], states=['x'],
                    params={'k': 2.0}, x0=[1.0], name='decay')
    loop = ct.interconnect([blk], outlist=['y'], name='closure_loop')
    be = PlanBackend(loop)
    assert be.cache.startswith('memory') and 'closure' in be.cache
    count = kc.COMPILED
    loop2 = ct.interconnect([blk], outlist=['y'], name='closure_loop2')
    PlanBackend(loop2)
    assert kc.COMPILED == count
    r = nfb.simulate(loop, 1.0, backend='compiled')
    np.testing.assert_allclose(r.outputs[0], 5.0 * np.exp(-r.time),
                               rtol=1e-6)


def test_a_kernel_that_raises_is_a_simulation_error_with_its_message():
    def boom(t, x, u, p, dx):
        if t > 0.25:
            raise ValueError('kernel gave up')
        dx[0] = -x[0]

    blk = nfb.Block(boom, None, inputs=[], outputs=['x'], states=['x'],
                    x0=[1.0], name='boom')
    loop = ct.interconnect([blk], outlist=['x'], name='boom_loop')
    with pytest.raises(nfb.SimulationError, match='raised') as err:
        nfb.simulate(loop, 1.0, backend='compiled')
    assert err.value.response.time[-1] <= 0.25 + 1e-12
    with pytest.raises(ValueError, match='kernel gave up'):
        PlanBackend(loop).rhs(0.5, [1.0], [])


def test_a_kernel_numba_cannot_compile_is_named():
    def bad(t, x, u, p, y):
        y[0] = {'a': object()}['a']         # noqa: not nopython

    blk = nfb.Block(None, bad, inputs=['x'], outputs=['y'], name='bad')
    lag = nfb.Block(_pi_update, None, inputs=['y'], outputs=['x'],
                    states=['x'], feedthrough=False, name='lag')
    loop = ct.interconnect([blk, lag], outlist=['x'], name='bad_loop')
    with pytest.raises(ValueError, match="output kernel of block 'bad'"):
        nfb.simulate(loop, 0.1, backend='compiled')


def test_compiling_is_announced_once_and_cache_cli(tmp_path, monkeypatch,
                                                   capsys):
    from nfblocks import cli
    monkeypatch.setenv('NFBLOCKS_CACHE_DIR', str(tmp_path))
    src = tmp_path / 'nfb_announce_kernels.py'
    src.write_text(textwrap.dedent('''
        def twice(t, x, u, p, y):
            y[0] = 2.0 * p.c * u[0]
    '''))
    spec = importlib.util.spec_from_file_location('nfb_announce_kernels', src)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    blk = nfb.Block(None, mod.twice, inputs=['a'], outputs=['b'],
                    params={'c': 1.5}, name='twice')
    ent = kc.entries_for(blk)[1]
    err = capsys.readouterr().err
    assert 'nfblocks: compiling 1 block kernel (twice) of blocks twice' in err
    assert str(tmp_path) in err
    assert ent.cache == 'disk (new)'
    kc.entries_for(blk)
    assert capsys.readouterr().err == ''
    info = kc.cache_info()
    assert info['kernels']['modules'] >= 1
    assert 'nfb_announce_kernels.twice' in info['kernels']['entries']
    assert cli.main(['cache', 'info']) == 0
    out = capsys.readouterr().out
    assert str(tmp_path) in out and 'nfb_announce_kernels.twice' in out
    assert cli.main(['cache', 'clear']) == 0
    assert kc.cache_info()['kernels']['modules'] == 0
    assert not (tmp_path / 'kernels').exists()


def test_plan_layout_reads_back_the_params():
    loop = sc.build(1, 'nfn', T=1.0).system
    pl = build_plan(loop)
    a = pl.pack({'Kv': 33.0, 'Df': [2.0, 1.0]})
    found = {}
    for slots, leaf in zip(pl._slots, pl.graph.leaves):
        for name, off, size in slots:
            found[(leaf.name, name)] = a[off:off + size]
    assert found[('torque', 'Kv')].tolist() == [33.0, 0.0, 0.0, 33.0]
    assert found[('nfn', 'Df')].tolist() == [2.0, 1.0]
    assert pl.I.dtype == np.int64 and a[5] == pl.I.ctypes.data


def test_run_info_says_what_ran_and_survives_save_and_load(tmp_path):
    from nfblocks.engine.limits import RunInfo
    loop = sc.build(1, 'nn', T=1.0).system
    first = nfb.simulate(loop, 1.0, backend='compiled')
    info = first.run_info
    assert isinstance(info, RunInfo)
    assert (info.backend, info.nfev) == (first.backend, first.nfev)
    assert info.wall_time == first.wall_time > info.compile_time > 0
    assert info.cache in ('disk (new)', 'disk (warm)', 'disk (in process)')
    second = nfb.simulate(loop, 1.0, backend='compiled')
    assert second.run_info.compile_time == 0.0
    assert second.run_info.cache is None
    sched = nfb.simulate(loop, 1.0, backend='scheduled')
    assert sched.run_info.backend == 'scheduled'
    assert sched.run_info.cache is None
    path = tmp_path / 'run.npz'
    nfb.save(first, path)
    assert nfb.load(path).run_info == info
