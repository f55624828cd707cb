"""The examples: their command lines and docstrings, and the runs that no
other test file makes, on short horizons."""

import ast
import importlib.util
import pathlib
import re

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
SCRIPTS = sorted(p.name for p in EXAMPLES.glob('*.py'))


def load(name):
    spec = importlib.util.spec_from_file_location(name[:-3], EXAMPLES / name)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(autouse=True)
def _examples_importable(monkeypatch):
    # as when a script runs from examples/: three_link_nfn imports own_blocks
    monkeypatch.syspath_prepend(str(EXAMPLES))
    yield
    import matplotlib.pyplot as plt
    plt.close('all')                 # the examples leave their figures open


@pytest.mark.parametrize('name', SCRIPTS)
def test_docstring_starts_with_an_rst_title(name):
    """sphinx-gallery takes the first line of the docstring, underlined
    with '=', as the example's title; the docstring says what it writes."""
    doc = ast.get_docstring(ast.parse((EXAMPLES / name).read_text()),
                            clean=False)
    assert doc, f'{name} has no module docstring'
    lines = doc.strip().splitlines()
    assert len(lines) > 2 and re.fullmatch('=+', lines[1]), lines[:2]
    assert len(lines[1]) == len(lines[0]), 'the underline must match the title'
    assert '--out' in doc and 'writes' in doc


@pytest.mark.parametrize('name', SCRIPTS)
def test_every_example_takes_an_output_folder(name, capsys):
    with pytest.raises(SystemExit) as exc:
        load(name).main(['--help'])
    assert exc.value.code == 0
    usage = capsys.readouterr().out
    assert '--out' in usage
    assert 'docs/img' not in usage


def test_output_defaults_to_the_current_folder(tmp_path, monkeypatch):
    img = ROOT / 'docs' / 'img' / 'ctpd_bode.png'
    before = img.stat().st_mtime_ns if img.exists() else None
    monkeypatch.chdir(tmp_path)
    load('operating_point_bode.py').main([])
    assert (tmp_path / 'ctpd_bode.png').stat().st_size > 10_000
    assert (img.stat().st_mtime_ns if img.exists() else None) == before


def test_three_link_example(tmp_path, capsys):
    load('three_link_nfn.py').main(['--T', '6', '--out', str(tmp_path)])
    out = capsys.readouterr().out
    rows = re.findall(r'^(.+?)\s+states\s+(\d+)\s+MSE\(t >= 5 s\) per joint: '
                      r'(.+)$', out, re.M)
    assert [r[0] for r in rows] == ['NFN (v = 300 e)', 'CT-PD, exact model',
                                    'plain PD, no model']
    n, partitions = 3, 5
    lf = 5 * n                            # first-order terms of x (5n entries)
    states = {label: int(k) for label, k, _ in rows}
    assert states == {'NFN (v = 300 e)': 2 * n + n * lf * partitions,
                      'CT-PD, exact model': 2 * n,       # static controller
                      'plain PD, no model': 2 * n + n}   # + the PID's integrals
    mse = {label: np.array([float(v) for v in vals.split(',')])
           for label, _, vals in rows}
    assert all(v.shape == (n,) for v in mse.values())
    # without a model nothing compensates gravity: PD tracks worst
    pd = mse['plain PD, no model'].sum()
    assert pd > mse['NFN (v = 300 e)'].sum()
    assert pd > mse['CT-PD, exact model'].sum()
    assert (tmp_path / 'three_link.png').stat().st_size > 10_000


def test_fmu_example(tmp_path, capsys):
    pytest.importorskip('fmpy')
    load('fmu_scenario1.py').main(['--T', '1', '--out', str(tmp_path)])
    out = capsys.readouterr().out
    for run in ('Python plant', 'FMU, Model Exchange', 'FMU, Co-Simulation'):
        assert re.search(rf'^{run}', out, re.M), out
    assert (tmp_path / 'fmu_scenario1.png').stat().st_size > 10_000
