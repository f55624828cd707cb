"""pytest plugin: python-control's own tests with
``control.input_output_response`` routed to :func:`nfblocks.simulate`.

Loaded with ``-p control_routing`` by :mod:`control_suite` into a pytest
run of the test files that ship with the installed control package.  It
writes every test's outcome (and the number of simulate calls each test
file made) as JSON to the file named by ``NFB_OUTCOMES``; with
``NFB_ROUTE=0`` it only records, so the same tests run unrouted.
"""

import functools
import json
import os
import re
import sys

import control
import pytest

import nfblocks as nfb

#: Tests whose expected values are bound to python-control's default
#: tolerances (scipy's rtol 1e-3, atol 1e-6): routed, they pass those to
#: simulate (test id without its parameters -> the reason, measured).
PYTHON_CONTROL_TOLERANCES = {
    'iosys_test.py::test_nonuniform_timepts':
        "compares runs of a random system on two input grids to 6 decimals "
        "absolute; at nfblocks' rtol 1e-7 outputs near 270 differ between "
        "the two runs by 6e-6 (2e-8 relative, inside the tolerance), in 3 "
        "runs of 6",
    'optimal_test.py::test_continuous_lqr':
        "checks the cost of a 5-point shooting solution against the LQR "
        "cost to 1.2x; the optimizer's answer moves with the simulation's "
        "accuracy: the ratio is 1.144 at python-control's tolerances "
        "(python-control's solver and nfblocks'), 1.402 with "
        "python-control's own solver at rtol 1e-7, atol 1e-9, and 1.522 "
        "at nfblocks' defaults",
}

#: Tests with parameters routed at python-control's tolerances (full test
#: id -> the reason, measured): expected failures whose check holds at
#: either tolerance, and costs far more time at nfblocks'.
PYTHON_CONTROL_TOLERANCES_FOR = {
    f'optimal_test.py::test_optimal_doc[shooting-3-{guess}-xfail]':
        "python-control expects this 3-point shooting problem not to "
        "converge and asserts that it does not (then xfails); it does not "
        "at either tolerance, but at nfblocks' rtol 1e-7 SLSQP takes 44 s "
        "(of 180 s for the four design files) to give up, at "
        "python-control's 0.2 s (both: the xfail's reason, 'optimization "
        "fails to converge', after its assert not result.success)"
    for guess in ('None', 'zero')
}

#: Modules of python-control that import input_output_response by name.
_IMPORTERS = ('control.nlsys', 'control.phaseplot')

_calls = {}
_outcomes = {}


def _route(fn):
    control.input_output_response = fn
    for name in _IMPORTERS:
        setattr(sys.modules[name], 'input_output_response', fn)


def _counted(fn):
    @functools.wraps(fn)
    def simulate(*args, **kwargs):
        key = os.environ.get('PYTEST_CURRENT_TEST', '?').split('::')[0]
        _calls[key] = _calls.get(key, 0) + 1
        return fn(*args, **kwargs)
    return simulate


def _routed():
    return os.environ.get('NFB_ROUTE', '1') != '0'


def pytest_configure(config):
    if _routed():
        _route(_counted(nfb.simulate))


def _key(nodeid):
    """``file.py::[Class::]test`` of a node id, without its parameters."""
    parts = nodeid.split('::')
    parts[0] = parts[0].rsplit('/', 1)[-1]
    return re.sub(r'\[.*\]$', '', '::'.join(parts))


@pytest.fixture(autouse=True)
def _python_control_tolerances(request):
    nodeid = request.node.nodeid
    full = _key(nodeid) + re.sub(r'^[^\[]*', '', nodeid)
    if _routed() and (_key(nodeid) in PYTHON_CONTROL_TOLERANCES
                      or full in PYTHON_CONTROL_TOLERANCES_FOR):
        _route(_counted(functools.partial(nfb.simulate, rtol=1e-3,
                                          atol=1e-6)))
        yield
        _route(_counted(nfb.simulate))
    else:
        yield


def pytest_runtest_logreport(report):
    nodeid = report.nodeid
    if report.failed:
        text = str(report.longrepr).strip().splitlines()
        _outcomes[nodeid] = ['failed', '\n'.join(text[-3:])[-600:]]
    elif report.skipped and nodeid not in _outcomes:
        _outcomes[nodeid] = ['skipped', '']
    elif report.when == 'call' and report.passed:
        _outcomes[nodeid] = ['passed', '']


def pytest_unconfigure(config):
    path = os.environ.get('NFB_OUTCOMES')
    if path:
        with open(path, 'w', encoding='utf-8') as fh:
            json.dump({'outcomes': _outcomes, 'calls': _calls}, fh)
