"""The bundled arm FMU and the Model Exchange block (issue 5)."""

import gc
import os
import re
import shutil
import zipfile

import numpy as np
import pytest

fmpy = pytest.importorskip('fmpy')
from fmpy.validation import validate_fmu  # noqa: E402
if shutil.which(os.environ.get('CC', 'cc')) is None and shutil.which('gcc') is None:
    pytest.skip('no C compiler', allow_module_level=True)

import nfblocks as nfb                                   # noqa: E402
from nfblocks import fmu as nfmu                         # noqa: E402
from nfblocks.fmu import _build                          # noqa: E402


# ------------------------------------------------------------------ build
def test_validate_fmu_finds_no_problem(arm_fmu):
    assert validate_fmu(str(arm_fmu)) == []


def test_bundled_fmu_is_cached_by_source_hash(arm_fmu):
    assert _build.sources_hash() in arm_fmu.name
    mtime = arm_fmu.stat().st_mtime_ns
    assert nfmu.bundled_arm_fmu() == arm_fmu
    assert arm_fmu.stat().st_mtime_ns == mtime          # not rebuilt


def test_fmu_contents(arm_fmu):
    import fmpy
    with zipfile.ZipFile(arm_fmu) as zf:
        names = set(zf.namelist())
    assert 'modelDescription.xml' in names
    assert 'sources/nfblocks_arm2.c' in names
    assert f'binaries/{fmpy.platform}/nfblocks_arm2{fmpy.sharedLibraryExtension}' in names
    md = fmpy.read_model_description(str(arm_fmu))
    assert md.modelExchange and md.coSimulation
    assert md.numberOfEventIndicators == 0
    assert not md.modelExchange.needsCompletedIntegratorStep
    assert [sf for sf in md.buildConfigurations[0].sourceFileSets[0].sourceFiles] == \
        ['nfblocks_arm2.c']


def test_model_description_matches_c_code():
    src = (_build.SOURCES_DIR / 'nfblocks_arm2.c').read_text()
    md = fmpy.read_model_description(str(_build.SOURCES_DIR / 'modelDescription.xml'))
    guid = re.search(r'#define MODEL_GUID "([^"]+)"', src).group(1)
    assert guid == md.guid
    enum = re.search(r'enum \{(.*?)N_VR', src, re.S).group(1)
    enum = re.sub(r'/\*.*?\*/', '', enum)
    c_names = [e.split('=')[0].strip() for e in enum.split(',') if e.strip()]
    expected = {'q1': 'VR_Q1', 'q2': 'VR_Q2', 'dq1': 'VR_DQ1', 'dq2': 'VR_DQ2',
                'der(q1)': 'VR_DER_Q1', 'der(q2)': 'VR_DER_Q2', 'der(dq1)': 'VR_DER_DQ1',
                'der(dq2)': 'VR_DER_DQ2', 'tau1': 'VR_TAU1', 'tau2': 'VR_TAU2',
                'tau_d1': 'VR_TAUD1', 'tau_d2': 'VR_TAUD2', 'm1': 'VR_M1', 'm2': 'VR_M2',
                'a1': 'VR_A1', 'a2': 'VR_A2', 'g': 'VR_G', 'h_max': 'VR_HMAX'}
    assert len(md.modelVariables) == len(c_names) == len(expected)
    for v in md.modelVariables:
        assert c_names.index(expected[v.name]) == v.valueReference, v.name
    starts = re.search(r'START\[N_VR\] = \{(.*?)\};', src, re.S).group(1)
    starts = [float(s) for s in starts.replace('\n', ' ').split(',')]
    for v in md.modelVariables:
        if v.start is not None:
            assert float(v.start) == starts[v.valueReference], v.name
    # states in order with their derivatives, outputs are the states
    assert [d.variable.derivative.name for d in md.derivatives] == ['q1', 'q2', 'dq1', 'dq2']
    assert [o.variable.name for o in md.outputs] == ['q1', 'q2', 'dq1', 'dq2']


def test_cli_build(tmp_path, capsys):
    out = tmp_path / 'arm.fmu'
    assert nfmu.main(['build', '--out', str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert validate_fmu(str(out)) == []
    assert nfmu.main(['build', '--out', str(tmp_path)]) == 0     # a directory
    assert (tmp_path / 'nfblocks_arm2.fmu').is_file()


def test_cli_build_reports_missing_compiler(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv('CC', str(tmp_path / 'no-such-compiler'))
    assert nfmu.main(['build', '--out', str(tmp_path / 'x.fmu')]) == 1
    assert 'C compiler' in capsys.readouterr().err


def test_fmpy_simulates_both_interfaces(arm_fmu):
    """fmpy's own drivers agree with each other (ME with CVode, CS with our RK4)."""
    res = {}
    for kind in ('ModelExchange', 'CoSimulation'):
        r = fmpy.simulate_fmu(str(arm_fmu), fmi_type=kind, stop_time=0.5,
                              output_interval=0.05, start_values={'tau1': 20.0, 'm2': 0.8},
                              relative_tolerance=1e-8)
        res[kind] = np.array([r[k][-1] for k in ('q1', 'q2')])
    np.testing.assert_allclose(res['ModelExchange'], res['CoSimulation'], atol=1e-5)


# ------------------------------------------------------------ ME block
def test_derivatives_equal_forward_dynamics(arm_fmu, rng):
    for _ in range(20):
        m1, m2, a1, a2 = rng.uniform(0.3, 3.0, 4)
        g = rng.uniform(0, 15)
        arm = nfb.TwoLinkArm(m1=m1, m2=m2, a1=a1, a2=a2, g=g)
        plant = nfmu.fmu_plant(arm_fmu, parameters=dict(m1=m1, m2=m2, a1=a1, a2=a2, g=g))
        for _ in range(25):
            x = rng.uniform(-4, 4, 4)
            u = rng.uniform(-50, 50, 4)
            t = rng.uniform(0, 10)
            dx = plant._rhs(t, x, u)
            want = arm.forward_dynamics(x[:2], x[2:], u[:2], u[2:])
            np.testing.assert_allclose(dx[:2], x[2:], rtol=0, atol=0)
            np.testing.assert_allclose(dx[2:], want, rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(plant._out(t, x, u), x)
        plant.fmu.free()


def test_default_signal_names_match_arm_plant(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu)
    ref = nfb.arm_plant(nfb.TwoLinkArm())
    assert plant.input_labels == ref.input_labels
    assert plant.output_labels == ref.output_labels
    assert plant.state_labels == ref.state_labels
    assert plant.name == 'plant'
    np.testing.assert_array_equal(plant.x0, np.zeros(4))
    assert not plant.feedthrough.any()


def test_mapping_renames_and_hides(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu, name='arm2', mapping={
        'q1': 'qa[0]', 'tau_d1': None, 'tau_d2': None})
    assert plant.name == 'arm2'
    assert plant.input_labels == ['tau[0]', 'tau[1]']
    assert plant.output_labels[0] == 'qa[0]' and plant.state_labels[0] == 'qa[0]'
    arm = nfb.TwoLinkArm()
    x, u = np.array([0.1, 0.2, 0.3, 0.4]), np.array([1.0, 2.0])
    np.testing.assert_allclose(plant._rhs(0, x, u)[2:],
                               arm.forward_dynamics(x[:2], x[2:], u), rtol=1e-12)
    ident = nfmu.fmu_plant(arm_fmu, mapping=lambda name: name)   # FMU names
    assert ident.input_labels == ['tau1', 'tau2', 'tau_d1', 'tau_d2']


def test_start_values_and_parameters_by_loop_name(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu, start_values={'q[1]': 0.5, 'dq1': -1.0},
                          parameters={'m2': 0.8})
    np.testing.assert_array_equal(plant.x0, [0.0, 0.5, -1.0, 0.0])


@pytest.mark.parametrize('kwargs, match', [
    (dict(parameters={'m3': 1.0}), "no variable 'm3'"),
    (dict(mapping={'tau3': 'x'}), "no variable 'tau3'"),
    (dict(mapping=3), 'mapping must be'),
    (dict(inputs=['q1']), 'inputs must name input variables'),
])
def test_bad_arguments(arm_fmu, kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        nfmu.fmu_plant(arm_fmu, **kwargs)


def test_invalid_parameter_is_an_fmu_error(arm_fmu):
    with pytest.raises(nfmu.FMUError, match='m2 must be finite and > 0') as info:
        nfmu.fmu_plant(arm_fmu, parameters={'m2': -1.0})
    assert info.value.status == 'Error'
    assert info.value.function == 'fmi2ExitInitializationMode'


def test_missing_file():
    with pytest.raises(ValueError, match='no such file'):
        nfmu.fmu_plant('/nonexistent/arm.fmu')


def _edited_fmu(src, dst, **attrs):
    """Copy an FMU, changing attributes in modelDescription.xml."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, 'w') as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == 'modelDescription.xml':
                text = data.decode()
                for old, new in attrs.items():
                    assert old in text
                    text = text.replace(old, new)
                data = text.encode()
            zout.writestr(item, data)
    return dst


def test_event_indicators_become_block_events(arm_fmu, tmp_path):
    """An FMU declaring event indicators is a block with events; this one's
    C code refuses fmi2GetEventIndicators, and the run says so."""
    fmu = _edited_fmu(arm_fmu, tmp_path / 'ev.fmu', **{
        'numberOfEventIndicators="0"': 'numberOfEventIndicators="2"'})
    plant = nfmu.fmu_plant(fmu)
    assert plant.events.n == 2 and plant.events.direction.tolist() == [0, 0]
    with pytest.raises(nfmu.FMUCallError, match='fmi2GetEventIndicators'):
        nfb.simulate(plant, 0.1, inputs=np.zeros(plant.ninputs))


def test_completed_integrator_step(arm_fmu, tmp_path):
    fmu = _edited_fmu(arm_fmu, tmp_path / 'cis.fmu', **{
        'completedIntegratorStepNotNeeded="true"': 'completedIntegratorStepNotNeeded="false"'})
    with pytest.raises(ValueError, match=r'completedIntegratorStep.*cosimulate'):
        nfmu.fmu_plant(fmu, strict=True)
    # default: accepted because the probe call asks for no event
    plant = nfmu.fmu_plant(fmu)
    assert plant.nstates == 4


def test_refuses_cs_only(arm_fmu, tmp_path):
    with zipfile.ZipFile(arm_fmu) as zf:
        text = zf.read('modelDescription.xml').decode()
    start = text.index('<ModelExchange')
    end = text.index('</ModelExchange>') + len('</ModelExchange>')
    fmu = _edited_fmu(arm_fmu, tmp_path / 'cs.fmu', **{text[start:end]: ''})
    with pytest.raises(ValueError, match=r'no Model Exchange interface.*cosimulate'):
        nfmu.fmu_plant(fmu)


def test_block_is_pure(arm_fmu, rng):
    plant = nfmu.fmu_plant(arm_fmu)
    x1, u1 = rng.normal(size=4), rng.normal(size=4) * 10
    first = plant._rhs(0.3, x1, u1)
    for _ in range(5):      # interleave other evaluations
        plant._rhs(rng.uniform(), rng.normal(size=4), rng.normal(size=4))
        plant._out(rng.uniform(), rng.normal(size=4), rng.normal(size=4))
    np.testing.assert_array_equal(plant._rhs(0.3, x1, u1), first)


def test_freed_block_raises(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu)
    plant.fmu.free()
    plant.fmu.free()          # idempotent
    with pytest.raises(RuntimeError, match='freed'):
        plant._rhs(0.0, np.zeros(4), np.zeros(4))


def test_jacobian(arm_fmu, rng):
    plant = nfmu.fmu_plant(arm_fmu)
    ref = nfb.arm_plant(nfb.TwoLinkArm())
    x, u = rng.normal(size=4), rng.normal(size=4) * 5
    for got, want in zip(plant.jacobian(0.0, x, u), ref.jacobian(0.0, x, u)):
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, atol=1e-7)


def test_reset_and_rerun_reproduce(arm_fmu):
    plant = nfmu.fmu_plant(arm_fmu, start_values={'q1': 0.2})
    loop = nfb.closed_loop(plant, nfb.ctpd_controller(nfb.TwoLinkArm()))
    r1 = nfb.simulate(loop, 1.0)
    r2 = nfb.simulate(loop, 1.0)
    np.testing.assert_array_equal(r1.states, r2.states)
    np.testing.assert_array_equal(plant.reset(), [0.2, 0.0, 0.0, 0.0])
    r3 = nfb.simulate(loop, 1.0)
    np.testing.assert_array_equal(r1.states, r3.states)


def _open_fds():
    try:
        return len(os.listdir('/proc/self/fd'))
    except OSError:      # pragma: no cover - not Linux
        return 0


def _maps_of(name):
    try:
        with open('/proc/self/maps') as f:
            return sum(name in line for line in f)
    except OSError:      # pragma: no cover
        return 0


def test_create_free_cycles_leak_no_handles(arm_fmu):
    from nfblocks.fmu import _fmi
    nfmu.fmu_plant(arm_fmu).fmu.free()       # warm up
    gc.collect()
    lib = _fmi.load(arm_fmu)     # one use kept: the library stays loaded through the cycles
    lib.functions(_fmi.ME), lib.functions(_fmi.CS)      # its binary loaded
    fds, maps = _open_fds(), _maps_of('nfblocks_arm2')
    logs = set(_fmi._logs)       # instances other tests keep alive
    for i in range(1000):
        if i % 2:
            plant = nfmu.fmu_plant(arm_fmu)
            plant._rhs(0.0, np.zeros(4), np.zeros(4))
            plant.fmu.free()
        else:          # freed by garbage collection; Co-Simulation instances too
            inst = _fmi.Instance(lib, _fmi.CS, 'slave')
            inst.setup_and_initialize(0.0, [])
            inst.call('fmi2DoStep', 0.0, 1e-3, 1)
            del inst
    del plant
    gc.collect()
    assert _open_fds() == fds
    assert _maps_of('nfblocks_arm2') == maps
    assert set(_fmi._logs) <= logs      # every instance made here is gone
    lib.release()                # the last use (unless another test keeps one): unloaded
    gc.collect()
    assert _maps_of('nfblocks_arm2') <= maps


def test_top_level_exports():
    """nfblocks re-exports the two entry points (wired in nfblocks/__init__.py)."""
    assert nfb.fmu_plant is nfmu.fmu_plant
    assert nfb.cosimulate is nfmu.cosimulate


def test_nfblocks_cli_fmu_build(tmp_path, capsys):
    from nfblocks.cli import main
    out = tmp_path / 'cli.fmu'
    assert main(['fmu', 'build', '--out', str(out)]) == 0
    assert validate_fmu(str(out)) == []


def test_model_exchange_calls_need_an_initialized_me_instance(arm_fmu):
    """The FMI 2.0 state machine: continuous-time mode only after
    initialization."""
    from nfblocks.fmu import _fmi
    lib = _fmi.load(arm_fmu)
    inst = _fmi.Instance(lib, _fmi.ME, 'sm')
    try:
        # before fmi2ExitInitializationMode: refused with fmi2Error (3)
        assert inst.f['fmi2EnterContinuousTimeMode'](inst.c) == 3
        assert inst.f['fmi2EnterEventMode'](inst.c) == 3
    finally:
        inst.free()


def test_a_mapping_that_gives_two_signals_one_name_is_refused(arm_fmu):
    # q1 mapped onto q2's loop name: two outputs (and states) of one label,
    # which python-control keeps once
    with pytest.raises(ValueError, match=r"block 'plant': outputs must have "
                       r"distinct names .* got \['q\[1\]'\] more than once"):
        nfmu.fmu_plant(arm_fmu, mapping={'q1': 'q[1]'})
