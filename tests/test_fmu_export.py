"""nfblocks.fmu.export: a Block or a loop of Blocks as a standalone FMI 2.0
FMU, checked against analytic solutions, against nfblocks' own runs of the
same system, by fmpy's validator, in a process that cannot import
nfblocks, numba or llvmlite, and back through fmu_plant."""

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip('fmpy')
if (shutil.which(os.environ.get('CC', 'cc')) or shutil.which('gcc')) is None:
    pytest.skip('no C compiler', allow_module_level=True)

import control as ct                                      # noqa: E402
from fmpy.validation import validate_fmu                  # noqa: E402

import nfblocks as nfb                                    # noqa: E402
from nfblocks.fmu import ExportError, export              # noqa: E402

HERE = Path(__file__).resolve().parent
K, A, X0 = 2.0, 1.5, 0.3


def lag_update(t, x, u, p, dx):
    dx[0] = -p.a * x[0] + u[0]


def lag_output(t, x, u, p, y):
    y[0] = p.k * u[0] + x[0]
    y[1] = x[0]


def lag_block():
    """y0 = k u + x, y1 = x, dx = -a x + u: with u = 1,
    x(t) = 1/a + (x0 - 1/a) exp(-a t)."""
    return nfb.Block(lag_update, lag_output, inputs=['u'],
                     outputs=['y', 'x_out'], states=['x'],
                     params={'k': K, 'a': A}, x0=[X0], name='lag')


def lag_exact(t, k=K, a=A):
    x = 1 / a + (X0 - 1 / a) * np.exp(-a * t)
    return k + x, x


def raising_output(t, x, u, p, y):
    if u[0] > p.limit:
        raise ValueError('input above the limit')
    y[0] = u[0]


@pytest.fixture(scope='module', params=[2, 3], ids=['fmi2', 'fmi3'])
def lag_fmu(request, tmp_path_factory):
    return export(lag_block(), tmp_path_factory.mktemp('lag') / 'lag.fmu',
                  fmi_version=request.param)


def _unit_input(stop):
    return np.array([(0.0, 1.0), (stop, 1.0)],
                    dtype=[('time', float), ('u', float)])


def test_lag_is_valid_and_names_its_variables(lag_fmu):
    assert validate_fmu(str(lag_fmu)) == []
    md = fmpy.read_model_description(str(lag_fmu))
    by = {v.name: v for v in md.modelVariables}
    assert by['u'].causality == 'input'
    assert by['y'].causality == by['x_out'].causality == 'output'
    assert float(by['x'].start) == X0 and by['der(x)'].derivative is by['x']
    assert by['k'].causality == 'parameter' and by['k'].variability == \
        'tunable' and float(by['k'].start) == K
    assert md.modelExchange is not None and md.coSimulation is not None
    assert by['solver.method'].type == ('Integer' if md.fmiVersion == '2.0'
                                        else 'Int32')


@pytest.mark.parametrize('fmi_type', ['ModelExchange', 'CoSimulation'])
def test_lag_matches_the_analytic_solution(lag_fmu, fmi_type):
    kw = {'relative_tolerance': 1e-10} if fmi_type == 'ModelExchange' else {}
    r = fmpy.simulate_fmu(str(lag_fmu), fmi_type=fmi_type, stop_time=2.0,
                          output_interval=0.1, input=_unit_input(2.0),
                          start_values={'k': 3.0}, **kw)
    y, x = lag_exact(r['time'], k=3.0)
    # RK4 at 1 ms on exp(-1.5 t): error ~ (1.5 h)^4 / 120 per unit time
    tol = 1e-8 if fmi_type == 'ModelExchange' else 1e-12
    assert np.abs(r['y'] - y).max() < tol
    assert np.abs(r['x_out'] - x).max() < tol


def test_dormand_prince_meets_its_tolerance(lag_fmu):
    r = fmpy.simulate_fmu(str(lag_fmu), fmi_type='CoSimulation',
                          stop_time=2.0, output_interval=0.5,
                          input=_unit_input(2.0),
                          start_values={'solver.method': 1,
                                        'solver.rtol': 1e-9,
                                        'solver.atol': 1e-11})
    y, _ = lag_exact(r['time'])
    err = np.abs(r['y'] - y).max()
    assert 0 < err < 1e-8


def test_the_exported_fmu_comes_back_through_fmu_plant(lag_fmu):
    blk = nfb.fmu_plant(lag_fmu)
    assert blk.input_labels == ['u'] and blk.output_labels == ['y', 'x_out']
    t = np.linspace(0.0, 2.0, 21)
    r = nfb.simulate(blk, t, U=np.ones((1, t.size)), params={'k': 3.0})
    y, x = lag_exact(t, k=3.0)
    assert np.abs(r.outputs[0] - y).max() < 1e-6
    assert np.abs(r.outputs[1] - x).max() < 1e-6
    orig = nfb.simulate(lag_block(), t, U=np.ones((1, t.size)),
                        params={'k': 3.0})
    assert np.abs(r.outputs - orig.outputs).max() < 1e-6


def gain_output(t, x, u, p, y):
    y[0] = p.k * u[0]


def test_a_shared_param_name_is_one_parameter(tmp_path):
    """Two gains in series, y = k1 k2 u, both named k: python-control
    merges the loop's params into one k for both blocks, and the FMU has
    one parameter k that sets both, as params= does in a simulation."""
    g1 = nfb.Block(None, gain_output, inputs=['u'], outputs=['v'],
                   params={'k': 2.0}, name='g1')
    g2 = nfb.Block(None, gain_output, inputs=['v'], outputs=['w'],
                   params={'k': 3.0}, name='g2')
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')          # the shared name, said once
        loop = ct.interconnect([g1, g2], inplist=['u'], inputs=['u'],
                               outlist=['w'], outputs=['w'], name='gains')
        path = export(loop, tmp_path / 'gains.fmu', progress=False)
        ref = nfb.simulate(loop, np.array([0.0, 1.0]), U=np.ones((1, 2)),
                           params={'k': 4.0}, backend='scheduled')
    by = {v.name: v for v in fmpy.read_model_description(
        str(path)).modelVariables if v.causality == 'parameter'}
    assert set(by) == {'k', 'solver.method', 'solver.step', 'solver.rtol',
                       'solver.atol'}
    r = fmpy.simulate_fmu(str(path), fmi_type='CoSimulation', stop_time=1.0,
                          output_interval=0.5, input=_unit_input(1.0),
                          start_values={'k': 4.0})
    assert np.allclose(r['w'], 16.0) and np.allclose(ref.outputs, 16.0)


def test_a_param_set_for_one_block_is_that_blocks_own(tmp_path):
    """params={'g2.k': 5.0} sets g2's copy of k apart (nfblocks' qualified
    names): the FMU then has g1.k and g2.k, with the values a simulation
    with those params uses, and setting g2.k changes g2's alone."""
    g1 = nfb.Block(None, gain_output, inputs=['u'], outputs=['v'],
                   params={'k': 2.0}, name='g1')
    g2 = nfb.Block(None, gain_output, inputs=['v'], outputs=['w'],
                   params={'k': 2.0}, name='g2')
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        loop = ct.interconnect([g1, g2], inplist=['u'], inputs=['u'],
                               outlist=['w'], outputs=['w'], name='gains')
        path = export(loop, tmp_path / 'gains.fmu', params={'g2.k': 5.0},
                      progress=False)
        ref = nfb.simulate(loop, np.array([0.0, 1.0]), U=np.ones((1, 2)),
                           params={'g2.k': 5.0}, backend='scheduled')
    by = {v.name: v for v in fmpy.read_model_description(
        str(path)).modelVariables if v.causality == 'parameter'}
    assert {'g1.k', 'g2.k'} <= set(by) and 'k' not in by
    assert (float(by['g1.k'].start), float(by['g2.k'].start)) == (2.0, 5.0)
    run = lambda **start: fmpy.simulate_fmu(               # noqa: E731
        str(path), fmi_type='CoSimulation', stop_time=1.0,
        output_interval=0.5, input=_unit_input(1.0), start_values=start)
    assert np.allclose(ref.outputs, 10.0)        # y = 2 * 5
    assert np.allclose(run()['w'], ref.outputs[-1])
    assert np.allclose(run(**{'g2.k': 7.0})['w'], 14.0)


def test_params_set_the_start_values(tmp_path):
    path = export(lag_block(), tmp_path / 'lag5.fmu', params={'k': 5.0},
                  progress=False)
    by = {v.name: v for v in fmpy.read_model_description(
        str(path)).modelVariables}
    assert float(by['k'].start) == 5.0 and float(by['a'].start) == A
    r = fmpy.simulate_fmu(str(path), fmi_type='CoSimulation', stop_time=1.0,
                          output_interval=0.5, input=_unit_input(1.0))
    assert np.abs(r['y'] - lag_exact(r['time'], k=5.0)[0]).max() < 1e-12


def test_an_error_in_the_compiled_code_is_an_fmi_error(tmp_path):
    blk = nfb.Block(None, raising_output, inputs=['u'], outputs=['y'],
                    params={'limit': 1.0}, name='guard')
    path = export(blk, tmp_path / 'guard.fmu')
    ok = fmpy.simulate_fmu(str(path), fmi_type='CoSimulation', stop_time=1.0,
                           output_interval=0.5,
                           input=np.array([(0.0, 0.5), (1.0, 0.5)],
                                          dtype=[('time', float),
                                                 ('u', float)]))
    assert np.allclose(ok['y'], 0.5)
    with pytest.raises(Exception, match='fmi2GetReal|Error'):
        fmpy.simulate_fmu(str(path), fmi_type='CoSimulation', stop_time=1.0,
                          output_interval=0.5,
                          input=np.array([(0.0, 2.0), (1.0, 2.0)],
                                         dtype=[('time', float),
                                                ('u', float)]))


def test_bad_arguments(tmp_path):
    blk = lag_block()
    with pytest.raises(ValueError, match="kind must be one of"):
        export(blk, tmp_path / 'a.fmu', kind='hybrid')
    with pytest.raises(ValueError, match='fmi_version must be 2 or 3'):
        export(blk, tmp_path / 'a.fmu', fmi_version=1)
    with pytest.raises(ValueError, match=r'must end in \.fmu'):
        export(blk, tmp_path / 'a.zip')
    with pytest.raises(ValueError, match='does not exist'):
        export(blk, tmp_path / 'no' / 'a.fmu')
    with pytest.raises(ValueError, match=r"params \['Kp'\] are not params"):
        export(blk, tmp_path / 'a.fmu', params={'Kp': 1.0})
    with pytest.raises(TypeError, match='must be an nfblocks.Block'):
        export(ct.rss(2, 1, 1), tmp_path / 'a.fmu')
    with pytest.raises(ValueError, match='C identifier'):
        export(blk, tmp_path / 'a.fmu', name='2lag')
    with pytest.raises(ValueError, match='step must be > 0'):
        export(blk, tmp_path / 'a.fmu', step=0.0)
    assert not list(tmp_path.iterdir())


def test_a_failed_build_writes_nothing_and_keeps_an_old_fmu(
        tmp_path, monkeypatch, lag_fmu):
    target = tmp_path / 'lag.fmu'
    shutil.copy(lag_fmu, target)
    before = target.read_bytes()
    monkeypatch.setenv('CC', str(tmp_path / 'no-such-cc'))
    with pytest.raises(ExportError, match='could not run the C compiler'):
        export(lag_block(), target, progress=False)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['lag.fmu']


def test_a_block_with_events_is_refused(tmp_path):
    ev = nfb.Events(times=[1.0])
    blk = nfb.Block(lag_update, lag_output, inputs=['u'],
                    outputs=['y', 'x_out'], states=['x'],
                    params={'k': K, 'a': A}, x0=[X0], events=ev, name='ev')
    with pytest.raises(ExportError, match=r"\['ev'\] declare events"):
        export(blk, tmp_path / 'ev.fmu')


# -- the paper's controller and loop -------------------------------------------

def _controller(system, name):
    """The loop without its plant: inputs q, dq; output tau."""
    ins = ['q[0]', 'q[1]', 'dq[0]', 'dq[1]']
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')          # unused outputs e, de
        return ct.interconnect([b for b in system.syslist
                                if b.name != 'plant'],
                               inplist=ins, inputs=ins,
                               outlist=['tau[0]', 'tau[1]'],
                               outputs=['tau[0]', 'tau[1]'], name=name)


def _fresh_master(arm_fmu, controller_fmu, step, T, params, out):
    """Run tests/fmu_master.py in a new process; its rows."""
    subprocess.run([sys.executable, str(HERE / 'fmu_master.py'), str(arm_fmu),
                    str(controller_fmu), repr(step), repr(T),
                    json.dumps(params), str(out)], check=True)
    return np.load(out)


def _cosimulated(arm_fmu, loop, T, step):
    r = nfb.cosimulate(arm_fmu, loop, T, step)
    i = [r.output_labels.index(f'q[{j}]') for j in range(2)]
    return r.time, r.outputs[i]


@pytest.mark.parametrize('controller', ['nfn', 'pid'])
def test_exported_controller_runs_without_python_packages(
        controller, arm_fmu, tmp_path):
    """The controller as a Co-Simulation FMU, coupled to the arm FMU by a
    master that has fmpy only, gives nfblocks' co-simulation of the same
    loop (the same coupling, RK4 at the same 1-ms step) to 1e-9 rad."""
    T, step = 5.0, 1e-3
    if controller == 'nfn':
        loop = nfb.scenarios.build(1, 'nfn', T=T).system
        params = {}
    else:
        sys.path.insert(0, str(HERE.parent / 'examples'))
        try:
            from own_blocks import pid
        finally:
            sys.path.pop(0)
        arm = nfb.TwoLinkArm()
        loop = nfb.closed_loop(nfb.arm_plant(arm), pid(), name='pid_loop')
        params = {'Kp': 400.0}              # set as the FMU's parameter
    fmu = export(_controller(loop, f'{controller}_controller'),
                 tmp_path / f'{controller}.fmu', kind='cs', step=step)
    assert validate_fmu(str(fmu)) == []
    rows = _fresh_master(arm_fmu, fmu, step, T, params, tmp_path / 'run.npy')
    assert not rows[:, 5].any()              # nfblocks was never imported
    if params:                               # the same loop built with Kp
        loop = nfb.closed_loop(nfb.arm_plant(arm), pid(Kp=400.0),
                               name='pid_loop')
    t, q = _cosimulated(arm_fmu, loop, T, step)
    assert np.array_equal(rows[:, 0], t)
    assert np.abs(rows[:, 1:3].T - q).max() < 1e-9


def test_closed_loop_as_model_exchange_matches_simulate(tmp_path):
    """Scenario 1's whole loop exported as Model Exchange and run by fmpy's
    CVode at rtol 1e-10 gives nfb.simulate's run (rtol 1e-7) to 1e-6 rad
    over the paper's 30 s."""
    s = nfb.scenarios.build(1, 'nfn')
    fmu = export(s.system, tmp_path / 'loop.fmu', kind='me')
    assert validate_fmu(str(fmu)) == []
    r = fmpy.simulate_fmu(str(fmu), fmi_type='ModelExchange', stop_time=s.T,
                          output_interval=0.01, relative_tolerance=1e-10,
                          output=['q[0]', 'q[1]'])
    ref = s.simulate()
    i = [ref.output_labels.index(f'q[{j}]') for j in range(2)]
    q = np.vstack([np.interp(ref.time, r['time'], r[f'q[{j}]'])
                   for j in range(2)])
    assert np.abs(q - ref.outputs[i]).max() < 1e-6


def test_command_line_export(tmp_path, capsys):
    from nfblocks.cli import main
    src = tmp_path / 'my_lag.py'
    src.write_text(
        "import nfblocks as nfb\n\n"
        "def out(t, x, u, p, y):\n    y[0] = p.k * u[0]\n\n"
        "def system():\n"
        "    return nfb.Block(None, out, inputs=['u'], outputs=['y'],\n"
        "                     params={'k': 4.0}, name='my gain')\n")
    fmu = tmp_path / 'g.fmu'
    assert main(['fmu', 'export', f'{src}:system', '--out', str(fmu),
                 '--kind', 'cs']) == 0
    assert capsys.readouterr().out.strip() == str(fmu)
    md = fmpy.read_model_description(str(fmu))
    assert md.coSimulation.modelIdentifier == 'my_gain'
    assert md.modelExchange is None
    r = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.5,
                          input=_unit_input(1.0))
    assert np.allclose(r['y'], 4.0)
    assert main(['fmu', 'export', f'{src}:nothing', '--out', str(fmu)]) == 1
    assert "has no 'nothing'" in capsys.readouterr().err
    assert main(['fmu', 'export', 'no_colon', '--out', str(fmu)]) == 1
    assert 'expected MODULE:OBJECT' in capsys.readouterr().err
