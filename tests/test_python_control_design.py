"""python-control's design tests (state feedback, estimators, optimal
control, flat systems) pass with ``input_output_response`` routed to
:func:`nfblocks.simulate`; see ``test_python_control_suite.py``."""

from test_python_control_suite import check

FILES = ('statefbk_test.py', 'stochsys_test.py', 'optimal_test.py',
         'flatsys_test.py')


def test_design_files(tmp_path):
    check(FILES, tmp_path)
