"""The README's code runs as written, and its Quick start has the two
commands CI relies on."""

import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parents[1] / 'README.md'


def blocks(lang):
    return re.findall(rf'```{lang}\n(.*?)```', README.read_text(), re.S)


def test_quick_start_has_two_commands():
    text = README.read_text()
    m = re.search(r'^## Quick start\s*$(.*?)(?=^## )', text, re.M | re.S)
    assert m, 'README needs a "## Quick start" section'
    cmds = re.findall(r'```bash\n(.*?)```', m.group(1), re.S)
    assert len(cmds) >= 2
    assert 'nfblocks paper' in cmds[0]
    assert 'pytest' in cmds[1]


@pytest.mark.parametrize('code', blocks('python'),
                         ids=lambda c: c.strip().splitlines()[0][:40])
def test_python_examples_run(code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, 'README.md', 'exec'), {'__name__': '__readme__'})
