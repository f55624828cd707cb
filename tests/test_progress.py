"""Progress output: updated in place on a terminal, one line per run in a
log (plus a heartbeat line for long runs), and never 100 % twice."""

import io

import nfblocks as nfb
from nfblocks.engine.simulation import _Progress


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _drive(stream, steps=50):
    prog = _Progress('run', 0.0, 1.0, stream=stream)
    for k in range(steps + 1):
        prog(k / steps)                   # the last call is at t = t1
    prog.done()
    return stream.getvalue()


def test_a_log_gets_one_line_per_run():
    text = _drive(io.StringIO())
    assert text.splitlines() == [text.strip()]
    assert '\r' not in text and text.startswith('run: 100% (')


def test_a_long_run_in_a_log_gets_heartbeat_lines(monkeypatch):
    monkeypatch.setattr(_Progress, 'HEARTBEAT', 0.0)
    lines = _drive(io.StringIO(), steps=4).splitlines()
    # t = 0, 0.25, 0.5, 0.75 print (0.0 s since the last line is enough);
    # t = 1 is left to done(): one 100 % line
    assert [ln.split()[1] for ln in lines] == ['0%', '25%', '50%', '75%',
                                               '100%']


def test_a_terminal_line_is_updated_in_place_and_ends_once():
    text = _drive(_Terminal())
    updates = text.split('\r')[1:]
    assert len(updates) == 10             # 0 %, 10 %, ..., 90 %, then 100 %
    assert text.count('100%') == 1 and text.endswith('\n')
    assert text.count('\n') == 1


def test_simulate_prints_one_line_into_a_log(capsys):
    loop = nfb.scenarios.build(2, 'ctpd', T=0.5).system
    nfb.simulate(loop, 0.5, progress='ctpd run', backend='scheduled')
    lines = [ln for ln in capsys.readouterr().err.splitlines()
             if ln.startswith('ctpd run:')]
    assert len(lines) == 1 and '100%' in lines[0]
