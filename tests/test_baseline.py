"""The hand-written benchmark baseline runs the same loop as the diagram,
so the speed ratios of benchmarks/ compare like with like."""

import importlib.util
import pathlib
import sys

BENCH = pathlib.Path(__file__).resolve().parents[1] / 'benchmarks'


def test_the_baseline_matches_the_diagram(capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    spec = importlib.util.spec_from_file_location(
        'baseline_nfn', BENCH / 'baseline_nfn.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rows, rhs_dev = mod.main(['--horizon', '0.5'])
    assert rhs_dev < 1e-12                # same right-hand side
    assert [r[0] for r in rows][1:] == ['hand-written numpy + solve_ivp',
                                        'hand-tuned numpy + solve_ivp']
    for label, wall, nfev, dev in rows[1:]:
        assert dev < 1e-9 and nfev == rows[0][2], label   # same run
    out = capsys.readouterr().out
    assert 'us/eval' in out and out.count('solve_ivp') == 2
    sys.modules.pop('baseline_nfn', None)
