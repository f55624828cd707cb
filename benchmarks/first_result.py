"""Time to first result: what a user waits for, on empty caches and warm.

    python benchmarks/first_result.py            # everything (about 10 min)
    python benchmarks/first_result.py --quick    # without nfblocks paper

Every measurement runs in a fresh child process, first with empty caches
(a new ``NFBLOCKS_CACHE_DIR`` and ``NUMBA_CACHE_DIR``: a fresh install),
then again with the caches that run left (warm).  Within a process the
first run of a loop includes compiling (or loading) its code, the second
does not.  Printed as tables, each figure also as a ratio to its baseline
measured in the same process tree:

1. first and second run per backend (``compiled``: the plan driver over
   per-kind kernel entries; ``compiled-inline``: one generated module per
   loop; ``scheduled``) for scenario 1 NFN (30 s), then in the same
   process a new loop shape: scenario 1 NN, a hand-built loop with other
   gains and another robust term, a user's Block loop; the three-link NFN
   loop and the UR5 NFN loop (with the robots extra) in processes of their
   own; the first ``linearize_along`` of scenario 3's CT-PD loop;
2. per-evaluation cost: the right-hand side alone (the plan driver against
   the inlined module, in a compiled loop over 200,000 evaluations) and a
   whole run (wall time / evaluations, CyRK's RK45 included);
3. ``nfblocks paper`` from the shell: first run on empty caches, warm, and
   warm with ``--backend scheduled``;
4. the targets, each with its measured ratio.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time

from backends import table

HERE = os.path.dirname(os.path.abspath(__file__))

_CHILD = textwrap.dedent(r'''
    import json, sys, time
    t0 = time.perf_counter()
    import numpy as np
    import nfblocks as nfb
    import nfblocks.paper.scenarios as sc
    T_IMPORT = time.perf_counter() - t0
    out = {'import': T_IMPORT}

    def two(key, make, backend, T):
        loop = make()
        t = time.perf_counter()
        r = nfb.simulate(loop, T, backend=backend)
        t1 = time.perf_counter() - t
        t = time.perf_counter()
        r = nfb.simulate(loop, T, backend=backend)
        t2 = time.perf_counter() - t
        out[key] = [t1, t2, r.nfev, r.backend]

    def handbuilt():
        arm = nfb.TwoLinkArm()
        return nfb.closed_loop(
            nfb.arm_plant(arm),
            nfb.nfn_estimator([[-35, -15, 30, 75, 100],
                               [10, 20, 75, 110, 170]], [1.8, 1.5],
                              bound=2.0),
            Kv=10.0, Lambda=3.0, robust=nfb.robust_term('tanh', 40.0))

    def three_link():
        arm = nfb.ThreeLinkArm()
        return nfb.closed_loop(
            nfb.arm_plant(arm),
            nfb.nfn_estimator([[-40, -10, 20, 60, 100]] * 3, 1.5,
                              modification=None), name='three_link')

    def ur5():
        sys.path.insert(0, HERE)
        import example_robot_data
        from robots import ur5_loop
        arm = nfb.SerialArm.from_pinocchio(
            example_robot_data.load('ur5').model)
        return ur5_loop(arm, 30.0)

    def user_loop():
        import control as ct
        from first_result_user import pi_block
        arm = nfb.TwoLinkArm()
        return ct.interconnect([nfb.arm_plant(arm),
                                nfb.sinusoid_reference(),
                                nfb.filtered_error(), pi_block()],
                               outlist=['e[0]', 'e[1]'], name='user_pi')

    what, backend = sys.argv[1], sys.argv[2]
    HERE = sys.argv[3]
    sys.path.insert(0, HERE)
    if what == 'scenario1':
        two('nfn', lambda: sc.build(1, 'nfn').system, backend, 30.0)
        two('nn', lambda: sc.build(1, 'nn').system, backend, 30.0)
        two('handbuilt', handbuilt, backend, 30.0)
        two('user', user_loop, backend, 30.0)
    elif what == 'three_link':
        two('three_link', three_link, backend, 30.0)
    elif what == 'ur5':
        two('ur5', ur5, backend, 30.0)
    elif what == 'linearize':
        loop = sc.build(3, 'ctpd', T=5.0).system
        r = nfb.simulate(loop, 5.0, backend='scheduled')
        t = time.perf_counter()
        nfb.linearize_along(loop, r, times=np.linspace(0, 5, 11))
        t1 = time.perf_counter() - t
        t = time.perf_counter()
        nfb.linearize_along(loop, r, times=np.linspace(0, 5, 11))
        out['linearize'] = [t1, time.perf_counter() - t, 0, 'jacobian']
    elif what == 'per_eval':
        import numba
        from nfblocks.engine.plan import PlanBackend, driver
        from nfblocks.engine.compiled import CompiledBackend
        loop = sc.build(1, 'nfn').system
        pb, cb = PlanBackend(loop), CompiledBackend(loop)
        run, ints = driver().run, driver().ints
        rimpl = cb.loop.module.rhs_impl

        @numba.njit
        def plan_loop(a, x, dy, n):
            I = ints(a)
            for k in range(n):
                run(I, I[0], 0.1 + 1e-6 * k, x, a, dy)

        @numba.njit
        def inline_loop(a, x, dy, u, n):
            for k in range(n):
                rimpl(dy, 0.1 + 1e-6 * k, x, a, u)

        x = np.random.default_rng(1).standard_normal(pb.loop.nstates) * 0.1
        dy, u, N = np.empty_like(x), np.zeros(0), 200000
        plan_loop(pb.args, x, dy, 10)
        inline_loop(cb.args, x, dy, u, 10)
        best = {}
        for name, f in (('plan', lambda: plan_loop(pb.args, x, dy, N)),
                        ('inline', lambda: inline_loop(cb.args, x, dy, u,
                                                       N))):
            b = 1e9
            for _ in range(5):
                t = time.perf_counter()
                f()
                b = min(b, time.perf_counter() - t)
            best[name] = b / N * 1e6
        runs = {}
        for be in ('compiled', 'compiled-inline', 'scheduled'):
            nfb.simulate(loop, 30.0, backend=be)
            b = 1e9
            for _ in range(3 if be == 'scheduled' else 7):
                t = time.perf_counter()
                r = nfb.simulate(loop, 30.0, backend=be)
                b = min(b, time.perf_counter() - t)
            runs[be] = [b, r.nfev]
        out['per_eval'] = {'rhs_us': best, 'runs': runs}
    print('@@' + json.dumps(out))
''')

_USER = textwrap.dedent('''
    """A user's PI controller Block for benchmarks/first_result.py."""
    import nfblocks as nfb


    def pi_output(t, x, u, p, y):
        n = y.size
        for i in range(n):
            y[i] = p.Kp * u[i] + p.Kd * u[n + i] + p.Ki * x[i]


    def pi_update(t, x, u, p, dx):
        for i in range(dx.size):
            dx[i] = u[i]


    def pi_block():
        return nfb.Block(pi_update, pi_output,
                         inputs=['e[0]', 'e[1]', 'de[0]', 'de[1]'],
                         outputs=['tau[0]', 'tau[1]'],
                         states=['z[0]', 'z[1]'],
                         params={'Kp': 400.0, 'Kd': 40.0, 'Ki': 50.0},
                         feedthrough=True, name='pi')
''')


def child(what, backend, env, workdir):
    p = subprocess.run([sys.executable, '-c', _CHILD, what, backend,
                        workdir], env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{what} {backend} failed:\n{p.stderr[-3000:]}")
    line = [ln for ln in p.stdout.splitlines() if ln.startswith('@@')][-1]
    return json.loads(line[2:])


def fresh_env(root):
    env = dict(os.environ)
    env['NFBLOCKS_CACHE_DIR'] = os.path.join(root, 'nfblocks')
    env['NUMBA_CACHE_DIR'] = os.path.join(root, 'numba')
    env['MPLBACKEND'] = 'Agg'
    return env


def shell_time(cmd, env, cwd):
    t = time.perf_counter()
    subprocess.run(cmd, env=env, cwd=cwd, check=True, capture_output=True)
    return time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true',
                    help='skip nfblocks paper and the UR5 loop')
    args = ap.parse_args(argv)
    work = tempfile.mkdtemp(prefix='nfb-first-')
    with open(os.path.join(work, 'first_result_user.py'), 'w') as fh:
        fh.write(_USER)
    try:
        import pinocchio  # noqa: F401
        have_robots = not args.quick
    except ImportError:
        have_robots = False
    results = {}
    rows = []
    for backend in ('compiled', 'compiled-inline', 'scheduled'):
        root = os.path.join(work, f'caches-{backend}')
        env = fresh_env(root)
        for state in ('empty', 'warm'):
            for what in (['scenario1', 'three_link']
                         + (['ur5'] if have_robots else [])):
                res = child(what, backend, env, work)
                for key, val in res.items():
                    if key == 'import':
                        continue
                    results[(backend, state, key)] = val
                    rows.append((key, backend, state, f'{val[0]:.3f}',
                                 f'{val[1]:.4f}', val[2], val[3]))
    table('1. first and second run (30 s each; a row\'s first run in a '
          'process that ran the rows above it: new loop shapes)', rows,
          ('loop', 'backend', 'caches', 'first s', 'second s', 'rhs evals',
           'ran on'))
    lin = []
    env = fresh_env(os.path.join(work, 'caches-lin'))
    for state in ('empty', 'warm'):
        v = child('linearize', 'scheduled', env, work)['linearize']
        results[('lin', state)] = v
        lin.append(('linearize_along, scenario 3 CT-PD, 11 points', state,
                    f'{v[0]:.3f}', f'{v[1]:.4f}'))
    table('   first linearize_along (Jacobian kernels)', lin,
          ('what', 'caches', 'first s', 'second s'))

    pe = child('per_eval', 'compiled', fresh_env(os.path.join(
        work, 'caches-compiled')), work)['per_eval']
    r = pe['runs']
    us = pe['rhs_us']
    table('2. per evaluation, scenario 1 NFN (104 states)', [
        ('rhs alone, compiled loop of 200,000', f"{us['plan']:.3f}",
         f"{us['inline']:.3f}", '-', f"{us['plan'] / us['inline']:.2f}"),
        ('whole 30-s run / evaluations',
         f"{r['compiled'][0] / r['compiled'][1] * 1e6:.3f}",
         f"{r['compiled-inline'][0] / r['compiled-inline'][1] * 1e6:.3f}",
         f"{r['scheduled'][0] / r['scheduled'][1] * 1e6:.2f}",
         f"{r['compiled'][0] / r['compiled-inline'][0]:.2f}"),
        ('whole 30-s run, s', f"{r['compiled'][0]:.4f}",
         f"{r['compiled-inline'][0]:.4f}", f"{r['scheduled'][0]:.3f}",
         f"plan/scheduled = 1/{r['scheduled'][0] / r['compiled'][0]:.1f}"),
    ], ('what', 'plan us', 'inline us', 'scheduled us', 'plan/inline'))

    paper = {}
    if not args.quick:
        env = fresh_env(os.path.join(work, 'caches-paper'))
        out = os.path.join(work, 'paper')
        cmd = [sys.executable, '-m', 'nfblocks.cli', 'paper', '--out', out,
               '--force', '--quiet']
        paper['first'] = shell_time(cmd, env, work)
        paper['warm'] = shell_time(cmd, env, work)
        paper['scheduled'] = shell_time(cmd + ['--backend', 'scheduled'],
                                        env, work)
        table('3. nfblocks paper (shell, wall clock)', [
            ('first, empty caches', f"{paper['first']:.1f}"),
            ('warm, default backend', f"{paper['warm']:.1f}"),
            ('warm, --backend scheduled', f"{paper['scheduled']:.1f}")],
            ('run', 's'))

    def ratio(a, b):
        return a / b if b else float('nan')

    targ = []

    def row(name, value, limit, text):
        targ.append((name, text, f'{value:.2f}', f'<= {limit:g}',
                     'met' if value <= limit else 'NOT met'))

    for key, label in (('nn', 'scenario 1 NN after NFN'),
                       ('handbuilt', 'hand-built loop, other gains/robust'),
                       ('user', "user Block loop")):
        c = results[('compiled', 'warm', key)][0]
        s = results[('scheduled', 'warm', key)][1]
        row(f'1. new shape, warm kernels: {label}', c / max(1.0, 1.25 * s),
            1.0, f'{c:.3f} s / max(1 s, 1.25 x {s:.3f} s)')
    for key in ('three_link',) + (('ur5',) if have_robots else ()):
        c = results[('compiled', 'warm', key)][0]
        s = results[('scheduled', 'warm', key)][1]
        row(f'1. new process, warm kernels: {key}', c / max(1.0, 1.25 * s),
            1.0, f'{c:.3f} s / max(1 s, 1.25 x {s:.3f} s)')
    e = results[('compiled', 'empty', 'nfn')][0]
    row('2. empty caches: first scenario-1 run (s)', e, 5.0, f'{e:.1f} s')
    if paper:
        row('2. empty caches: first paper / warm scheduled paper',
            ratio(paper['first'], paper['scheduled']), 1.25,
            f"{paper['first']:.0f} s / {paper['scheduled']:.0f} s")
    for state in ('empty', 'warm'):
        for key in ('nfn', 'nn', 'handbuilt', 'user', 'three_link'):
            c = results[('compiled', state, key)][0]
            s = results[('scheduled', state, key)][0]
            row(f'3. auto vs scheduled, one run, {state}: {key}',
                ratio(c, s), 1.25, f'{c:.2f} s / {s:.2f} s')
    row('4. steady state, scenario 1: compiled / scheduled',
        ratio(r['compiled'][0], r['scheduled'][0]), 1 / 20,
        f"1/{r['scheduled'][0] / r['compiled'][0]:.1f}")
    c3 = results[('compiled', 'warm', 'three_link')][1]
    s3 = results[('scheduled', 'warm', 'three_link')][1]
    row('4. steady state, three-link: compiled / scheduled', ratio(c3, s3),
        1 / 20, f'1/{s3 / c3:.1f}')
    if paper:
        row('4. paper warm / paper --backend scheduled',
            ratio(paper['warm'], paper['scheduled']), 1 / 5,
            f"{paper['warm']:.1f} s / {paper['scheduled']:.1f} s")
    table('4. targets', targ, ('target', 'measured', 'ratio', 'limit',
                               'verdict'))


if __name__ == '__main__':
    main()
