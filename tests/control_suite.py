"""Run python-control's own test files (those shipped with the installed
control package) with ``input_output_response`` routed to
:func:`nfblocks.simulate` (the plugin :mod:`control_routing`), rerun
unrouted every test that fails routed, and return what fails only routed.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import control

#: The test files of the installed python-control.
CONTROL_TESTS = Path(control.__file__).parent / 'tests'
_HERE = Path(__file__).parent

#: Tests that fail routed for a reason of their own (test id -> the
#: measured reason); none today.
EXPECTED_FAILURES = {}


def _pytest(args, tmp, routed, name):
    """One pytest run over ``args`` in a fresh process; its outcomes."""
    out = tmp / f'{name}.json'
    ini = tmp / 'pytest.ini'
    ini.write_text('[pytest]\n', encoding='utf-8')
    env = dict(os.environ, NFB_OUTCOMES=str(out),
               NFB_ROUTE='1' if routed else '0', MPLBACKEND='Agg',
               PYTHONPATH=os.pathsep.join(
                   [str(_HERE)] + [p for p in [os.environ.get('PYTHONPATH')]
                                   if p]))
    env.pop('PYTEST_ADDOPTS', None)
    cmd = [sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
           '-p', 'control_routing', '-c', str(ini), '--rootdir',
           str(CONTROL_TESTS), '--tb=short', *args]
    proc = subprocess.run(cmd, cwd=CONTROL_TESTS, env=env, text=True,
                          capture_output=True, timeout=1800)
    if not out.exists():
        raise RuntimeError(f"the pytest run wrote no outcomes (exit "
                           f"{proc.returncode}):\n{proc.stdout[-3000:]}\n"
                           f"{proc.stderr[-3000:]}")
    return json.loads(out.read_text(encoding='utf-8'))


def routed_regressions(files, tmp):
    """Run ``files`` (names in :data:`CONTROL_TESTS`) routed; return
    (outcomes routed, calls to simulate per file, the tests that fail
    routed but pass unrouted with the routed failure's last lines)."""
    missing = [f for f in files if not (CONTROL_TESTS / f).exists()]
    if missing:
        raise FileNotFoundError(f"python-control's tests {missing} are not "
                                f"in {CONTROL_TESTS}")
    routed = _pytest(list(files), tmp, True, 'routed')
    failed = sorted(k for k, (o, _) in routed['outcomes'].items()
                    if o == 'failed')
    regressions = {}
    if failed:
        plain = _pytest(failed, tmp, False, 'unrouted')['outcomes']
        regressions = {k: routed['outcomes'][k][1] for k in failed
                       if plain.get(k, ['?'])[0] == 'passed'
                       and k not in EXPECTED_FAILURES}
    return routed['outcomes'], routed['calls'], regressions
