"""A user's Block that is wrong in a way the package can see is an error
naming the block and the kernel, at construction where it can be checked
and in the run otherwise: repeated signal names, a kernel of the wrong
signature, one that indexes past its arrays or leaves an entry of its
output unwritten, outputs that turn NaN while the states stay finite."""

import numpy as np
import pytest

import nfblocks as nfb


def _decay(t, x, u, p, dx):
    dx[0] = -x[0]


def _copy(t, x, u, p, y):
    y[0] = x[0]


def _block(update=_decay, output=_copy, **kw):
    args = dict(inputs=0, outputs=['y'], states=['x'], x0=[1.0], name='own')
    args.update(kw)
    return nfb.Block(update, output, **args)


@pytest.mark.parametrize('kind, kw', [
    ('outputs', dict(outputs=['y', 'y'])),
    ('states', dict(states=['a', 'a'], x0=[1.0, 1.0])),
    ('inputs', dict(inputs=['u', 'v', 'u'])),
])
def test_a_name_given_twice_is_refused(kind, kw):
    # python-control keeps one label for both: a wire by name reached one
    # of the two signals only
    with pytest.raises(ValueError, match=rf"block 'own': {kind} must have "
                       rf"distinct names .* got \['\w'\] more than once"):
        _block(**kw)


def test_a_kernel_of_the_wrong_signature_is_refused_at_construction():
    def update(t, x, u, p):                   # no dx
        pass

    with pytest.raises(TypeError, match=r"block 'own': its update kernel "
                       r"must take \(t, x, u, p, dx\), got update\(t, x, u, "
                       r"p\)"):
        _block(update)

    def jac(t, x, u, p, extra):
        pass
    with pytest.raises(TypeError, match=r"its jacobian kernel must take "
                       r"\(t, x, u, p\)"):
        _block(jacobian=jac)


def test_a_kernel_that_writes_past_its_array_is_refused():
    def update(t, x, u, p, dx):
        dx[0] = -x[0]
        dx[1] = 0.0                            # one state only

    with pytest.raises(IndexError, match=r"block 'own': its update kernel "
                       r"indexes past an array at t = 0 \(x has 1 entries, "
                       r"u 0, dx 1\)"):
        _block(update)


def test_an_entry_left_unwritten_is_refused():
    def update(t, x, u, p, dx):
        dx[0] = -x[0]                          # dx[1] left as it was

    with pytest.raises(ValueError, match=r"its update kernel must write every"
                       r" entry of dx on every call; .* left dx\[1\] "
                       r"unwritten"):
        _block(update, states=['a', 'b'], x0=[1.0, 2.0])

    def output(t, x, u, p, y):
        y[1] = x[0]

    with pytest.raises(ValueError, match=r"output kernel .* left y\[0\] "
                       r"unwritten"):
        _block(output=output, outputs=['y0', 'y1'])


def test_a_kernel_that_writes_nan_itself_is_not_mistaken_for_unwritten():
    # the marker is a NaN no arithmetic makes: a computed NaN is written
    def output(t, x, u, p, y):
        y[0] = np.sqrt(-1.0 + 0.0 * x[0])

    with np.errstate(invalid='ignore'):
        b = _block(output=output)
        assert np.isnan(b.output(0.0, [1.0], []))[0]


def test_a_2d_x0_is_refused():
    with pytest.raises(ValueError, match=r"x0 of block 'own' must be a "
                       r"vector of 2 values, got shape \(1, 2\)"):
        _block(states=['a', 'b'], x0=[[1.0, 2.0]])


def _late_nan(t, x, u, p, y):
    y[0] = x[0]
    y[1] = np.nan if t > 0.5 else 1.0


@pytest.mark.parametrize('backend', ['scheduled', 'python-control',
                                     'compiled'])
def test_outputs_that_turn_nan_stop_the_run_as_diverged(backend):
    b = _block(output=_late_nan, outputs=['a', 'b'])
    t = np.linspace(0, 1, 11)
    with pytest.raises(nfb.SimulationDiverged, match=r"outputs \['b'\] are "
                       r"not finite at t = 0.6 s although the states are") \
            as err:
        nfb.simulate(b, t, backend=backend)
    # the run up to the last finite output, exact
    r = err.value.response
    assert err.value.signals == ['b']
    assert np.allclose(r.time, t[:6])
    assert np.allclose(r.outputs[0], np.exp(-t[:6]), rtol=1e-5)
    assert np.all(r.outputs[1] == 1.0)
    # ignore_errors: the same response, flagged
    r2 = nfb.simulate(b, t, backend=backend, ignore_errors=True)
    assert not r2.success and np.allclose(r2.time, t[:6])


def _nan_jacobian(t, x, u, p):
    return (np.array([[np.nan]]), np.zeros((1, 0)), np.ones((1, 1)),
            np.zeros((1, 0)))


def test_a_jacobian_that_returns_nan_is_an_error_naming_the_block():
    b = _block(jacobian=_nan_jacobian)
    resp = nfb.simulate(b, np.linspace(0, 1, 5), backend='scheduled')
    with pytest.raises(ValueError, match=r"block 'own': its jacobian returned "
                       r"a non-finite A at t = 0 \(x = \[1.0\], u = \[\]\)"):
        nfb.linearize_along(b, resp)
    with pytest.raises(ValueError, match=r"block 'own': its jacobian returned "
                       r"a non-finite A"):
        nfb.simulate(b, np.linspace(0, 1, 5), backend='scheduled',
                     solve_ivp_method='Radau')


# ------------------------------------------------ property: the kernel probe
hypothesis = pytest.importorskip('hypothesis')
from hypothesis import given, settings, strategies as st  # noqa: E402


def _writer(indices, value):
    """A kernel that writes ``value`` into ``out[indices]`` only."""
    idx = tuple(indices)

    def kernel(t, x, u, p, out):
        for i in idx:
            out[i] = value
    return kernel


@settings(deadline=None, database=None, max_examples=60)
@given(nx=st.integers(1, 5), ny=st.integers(1, 5), nu=st.integers(0, 3),
       data=st.data())
def test_the_probe_names_exactly_the_entries_left_unwritten(nx, ny, nu,
                                                            data):
    # random sizes, random subsets of dx and y written, with a value that
    # may itself be NaN or inf: construction fails iff an entry is left,
    # and the message lists exactly those entries
    wx = data.draw(st.sets(st.integers(0, nx - 1)), label='dx written')
    wy = data.draw(st.sets(st.integers(0, ny - 1)), label='y written')
    value = data.draw(st.sampled_from([0.0, 1.5, np.nan, np.inf]))
    kw = dict(inputs=nu, outputs=ny, states=nx, name='rand')
    missing_x = sorted(set(range(nx)) - wx)
    missing_y = sorted(set(range(ny)) - wy)
    if not missing_x and not missing_y:
        b = nfb.Block(_writer(wx, value), _writer(wy, value), **kw)
        assert b.nstates == nx and b.noutputs == ny
        return
    with pytest.raises(ValueError) as err:
        nfb.Block(_writer(wx, value), _writer(wy, value), **kw)
    msg = str(err.value)
    # the update kernel is probed first
    out, missing = ('dx', missing_x) if missing_x else ('y', missing_y)
    assert f"left {', '.join(f'{out}[{i}]' for i in missing)} unwritten" \
        in msg
