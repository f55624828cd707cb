"""python-control's own tests pass with ``input_output_response`` routed to
:func:`nfblocks.simulate`: it takes every argument python-control takes,
with the same meaning (the I/O-system, time-response and response-data
files; the design files are in ``test_python_control_design.py``).

Where a test's expected values are bound to python-control's default
tolerances, the routed call passes them (``rtol=1e-3, atol=1e-6``); the
tests and the measured reasons are in ``control_routing.py``.
"""

from control_suite import routed_regressions

FILES = ('iosys_test.py', 'nlsys_test.py', 'interconnect_test.py',
         'timeresp_test.py', 'trdata_test.py', 'response_test.py',
         'kwargs_test.py', 'phaseplot_test.py', 'timeplot_test.py')


def check(files, tmp_path):
    outcomes, calls, regressions = routed_regressions(files, tmp_path)
    passed = sum(o == 'passed' for o, _ in outcomes.values())
    assert passed > 20 * len(files), (passed, len(outcomes))
    # every file reached nfblocks.simulate (the routing is in place), but
    # response_test.py, which names input_output_response in a comment only
    assert set(calls) == set(files) - {'response_test.py'}, calls
    assert not regressions, '\n\n'.join(
        f'{k}\n{v}' for k, v in regressions.items())


def test_io_and_response_files(tmp_path):
    check(FILES, tmp_path)
