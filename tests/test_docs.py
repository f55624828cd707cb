"""The documentation builds with Sphinx (warnings are errors), its API pages
list the public names, its gallery shows a figure of every example, and
every python code block of docs/ runs as written.

The build runs on a copy of docs/, examples/ and README.md in a temporary
folder, so that it starts from no generated page (every example runs) and
leaves nothing in the repository.
"""

import html
import html.parser
import importlib
import os
import pathlib
import re
import shutil
import subprocess
import sys
import textwrap
import types

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs'
EXAMPLES = ROOT / 'examples'
#: What a build writes into docs/ (ignored by git; not copied).
GENERATED = {'_build', 'generated', 'auto_examples', '_gallery_src',
             'sg_execution_times.rst'}
#: The modules of the API reference, as docs/api.rst lists them (read by
#: the docs extension, whose list the build uses).
sys.path.insert(0, str(DOCS / '_ext'))
try:
    from nfbdocs import API_MODULES
except ImportError:                    # no docutils: the docs tests skip
    API_MODULES = ()
finally:
    sys.path.pop(0)
EXPECTED_API_MODULES = {'nfblocks', 'nfblocks.plotting', 'nfblocks.fmu',
                        'nfblocks.analysis', 'nfblocks.models'}


def test_the_api_list_is_read_from_api_rst():
    if not API_MODULES:
        pytest.importorskip('docutils')
    assert API_MODULES[0] == 'nfblocks'
    assert EXPECTED_API_MODULES <= set(API_MODULES)
    assert len(set(API_MODULES)) == len(API_MODULES)
    for name in API_MODULES:
        importlib.import_module(name)


def _public(module):
    names = getattr(module, '__all__', None)
    if names is None:
        names = [n for n in dir(module) if not n.startswith('_')]
    return [n for n in names
            if not isinstance(getattr(module, n), types.ModuleType)]


# ---------------------------------------------------------------------------
# the build
# ---------------------------------------------------------------------------

@pytest.fixture(scope='module')
def site(tmp_path_factory):
    for mod in ('sphinx', 'numpydoc', 'sphinx_gallery', 'myst_parser'):
        pytest.importorskip(mod)       # pip install -e '.[docs]' (or .[test])
    tmp = tmp_path_factory.mktemp('docs')
    src = tmp / 'src'

    def ignore(folder, names):
        top = pathlib.Path(folder) == DOCS
        return [n for n in names
                if n == '__pycache__' or (top and n in GENERATED)]

    shutil.copytree(DOCS, src / 'docs', ignore=ignore)
    shutil.copytree(EXAMPLES, src / 'examples', ignore=ignore)
    shutil.copy(ROOT / 'README.md', src / 'README.md')
    out = tmp / 'html'
    proc = subprocess.run(
        [sys.executable, '-m', 'sphinx', '-W', '--keep-going', '-b', 'html',
         '-d', str(tmp / 'doctrees'), str(src / 'docs'), str(out)],
        capture_output=True, text=True, timeout=1800,
        env=dict(os.environ, MPLBACKEND='Agg'))
    assert proc.returncode == 0, (
        f'sphinx-build failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n'
        f'{proc.stderr[-8000:]}')
    return types.SimpleNamespace(out=out, src=src, stdout=proc.stdout,
                                 stderr=proc.stderr)


class _Links(html.parser.HTMLParser):
    """``(href, text)`` of every link of a page."""

    def __init__(self):
        super().__init__()
        self.links, self._open = [], []

    def handle_starttag(self, tag, attrs):
        if tag == 'a':
            self._open.append([dict(attrs).get('href', ''), ''])

    def handle_data(self, data):
        for link in self._open:
            link[1] += data

    def handle_endtag(self, tag):
        if tag == 'a' and self._open:
            href, text = self._open.pop()
            self.links.append((href, text.strip()))


def _links(page):
    parser = _Links()
    parser.feed(page.read_text(encoding='utf-8'))
    return parser.links


def _text(page):
    body = re.sub(r'<(script|style)\b.*?</\1>', ' ',
                  page.read_text(encoding='utf-8'), flags=re.S)
    return html.unescape(re.sub(r'<[^>]+>', ' ', body))


def test_build_has_no_warnings(site):
    assert 'build succeeded' in site.stdout
    assert 'WARNING' not in site.stderr


@pytest.mark.parametrize('modname', API_MODULES)
def test_api_page_links_every_public_name(site, modname):
    """Each public name of the module is a link on its page, to a page
    that exists (for ``nfblocks``: every name of the top level)."""
    module = importlib.import_module(modname)
    page = site.out / 'generated' / f'{modname}.html'
    links = {}
    for href, text in _links(page):
        links.setdefault(text, set()).add(href.partition('#')[0])
    missing = [n for n in _public(module) if n not in links]
    assert not missing, f'{page.name} does not list {missing}'
    for name in _public(module):
        assert any((page.parent / h).is_file() for h in links[name] if h), \
            f'{name}: no link to a page that exists ({links[name]})'


def test_api_index_lists_the_modules(site):
    texts = {text for _, text in _links(site.out / 'api.html')}
    assert set(API_MODULES) <= texts


def _example_skipped(site, script):
    return f'the gallery shows {script}.py without running it' in \
        site.stdout


@pytest.mark.parametrize('script', sorted(p.stem for p in
                                          EXAMPLES.glob('*.py')))
def test_gallery_shows_a_figure_of_every_example(site, script):
    if script in ('fmu_scenario1', 'export_controller') and \
            _example_skipped(site, script):
        pytest.skip('fmpy or a C compiler is missing: the FMU example did '
                    'not run')
    if script == 'robots_nfn' and _example_skipped(site, script):
        pytest.skip('Pinocchio or example-robot-data is missing: the robots '
                    'example did not run')
    images = sorted((site.out / '_images').glob(f'sphx_glr_{script}_0*.png'))
    assert images, f'the gallery has no figure of {script}.py'
    assert all(p.stat().st_size > 5_000 for p in images)
    page = (site.out / 'auto_examples' / f'{script}.html').read_text(
        encoding='utf-8')
    assert images[0].name in page
    # the example wrote its files into the build tree, not into its folder
    written = list((site.out / '_examples_output' / script).iterdir())
    assert written, f'{script}.py wrote nothing into its --out folder'
    for folder in (site.src / 'examples', site.src / 'docs' / '_gallery_src'):
        assert not [p for p in folder.iterdir() if p.suffix == '.png']


def test_no_page_mentions_the_spec_or_issue_numbers(site):
    pages = [p for p in site.out.rglob('*.html') if '_static' not in p.parts]
    assert len(pages) > 20
    for page in pages:
        text = _text(page)
        assert not re.search(r'SPEC', text), page
        assert not re.search(r'(?i)\bissues?\s*#?\d+|(?<![\w&])#\d+\b',
                             text), page


def test_the_readmes_links_reach_the_guides(site):
    """The README is the front page: every guide it links to is a page of
    the site, and the guides hold what the README only introduces (its
    first words of each topic are theirs); the command's help comes from
    its parser."""
    readme = (ROOT / 'README.md').read_text(encoding='utf-8')
    linked = set(re.findall(r'\]\(docs/([a-z_]+)\.md\)', readme))
    assert {'own_blocks', 'catalogue', 'paper', 'robots', 'fmu',
            'linearization', 'sweeps'} <= linked
    for page in linked:
        assert (site.out / f'{page}.html').exists(), page
    for page, words in (('hand_built_loop', "The paper's NFN loop of "
                         "section 6.2, wired by name"),
                        ('paper', 'runs all 13 controller runs'),
                        ('fmu', 'The plant can come from another tool as an '
                         'FMU'),
                        ('linearization', 'linearize_along')):
        text = ' '.join(_text(site.out / f'{page}.html').split())
        text = text.replace('\u2019', "'").replace('\u2018', "'")
        assert words in text, (page, words)
    paper = _text(site.out / 'paper.html')
    assert 'usage: nfblocks paper' in paper and '--out DIR' in paper


# ---------------------------------------------------------------------------
# the code blocks of docs/
# ---------------------------------------------------------------------------

_MD_FENCE = re.compile(
    r'^(?P<indent>[ \t]*)```(?:python|\{code-block\}\s+python)[^\n]*\n'
    r'(?P<code>.*?)^(?P=indent)```', re.M | re.S)
_RST_BLOCK = re.compile(
    r'^(?P<indent>[ \t]*)\.\. code-block:: python[^\n]*\n'
    r'(?:(?P=indent)[ \t]+:[^\n]*\n)*\n'
    r'(?P<code>(?:(?:(?P=indent)[ \t]+[^\n]*)?\n)+)', re.M)


def _doc_sources():
    for path in sorted(DOCS.rglob('*')):
        rel = path.relative_to(DOCS)
        if path.suffix in ('.md', '.rst') and rel.parts[0] not in GENERATED \
                and rel.parts[0] != '_templates':
            yield path


def code_blocks():
    """``(id, code)`` of every python code block of the docs' pages."""
    for path in _doc_sources():
        text = path.read_text(encoding='utf-8')
        pattern = _MD_FENCE if path.suffix == '.md' else _RST_BLOCK
        for m in pattern.finditer(text):
            line = text.count('\n', 0, m.start()) + 1
            code = textwrap.dedent(m.group('code'))
            yield f'{path.relative_to(DOCS)}:{line}', code


BLOCKS = list(code_blocks())


def test_code_block_patterns():
    md = ('text\n```python\nx = 1\n```\n\n* item\n\n  ```python\n'
          '  if x:\n      y = 2\n  ```\n```text\nnot python\n```\n')
    assert [textwrap.dedent(m.group('code')) for m in _MD_FENCE.finditer(md)] \
        == ['x = 1\n', 'if x:\n    y = 2\n']
    rst = ('Text.\n\n.. code-block:: python\n   :caption: c\n\n   a = 1\n\n'
           '   b = a\n\nMore text.\n')
    assert [textwrap.dedent(m.group('code')).strip()
            for m in _RST_BLOCK.finditer(rst)] == ['a = 1\n\nb = a']


def test_the_docs_have_code_blocks():
    pages = {block_id.partition(':')[0] for block_id, _ in BLOCKS}
    assert {'own_blocks.md', 'sweeps.md'} <= pages


@pytest.mark.parametrize('block_id, code', BLOCKS,
                         ids=[block_id for block_id, _ in BLOCKS])
def test_python_code_blocks_run(block_id, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)             # the blocks write files
    exec(compile(code, block_id, 'exec'), {'__name__': '__main__'})
