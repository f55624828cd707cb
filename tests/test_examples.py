"""The examples that no other test file runs, on short horizons."""

import importlib.util
import pathlib

import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / 'examples'


def load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / name)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_three_link_example(tmp_path, capsys):
    load('three_link_nfn.py').main(['--T', '6', '--out', str(tmp_path)])
    out = capsys.readouterr().out
    assert 'states  231' in out          # 4n + n*Lf*m = 6 + 3*15*5
    assert (tmp_path / 'three_link.png').stat().st_size > 10_000


def test_fmu_example(tmp_path, capsys):
    pytest.importorskip('fmpy')
    load('fmu_scenario1.py').main(['--T', '1', '--plot',
                                   str(tmp_path / 'fmu.png')])
    assert (tmp_path / 'fmu.png').exists()
