"""
NFN, one-layer NN and CT-PD on the UR5 and the Panda
====================================================

The paper compares its controllers on a two-link arm.  Here the same three
run on two real arms, loaded from their URDF files (example-robot-data)
as :class:`nfblocks.SerialArm`: the UR5 (6 joints) and the Panda (7 arm
joints, the two finger joints locked).  The NFN and NN loops run compiled
(the plant's dynamics are numba kernels), and so does CT-PD (its nominal
model's inverse dynamics is the serial chain's recursive Newton-Euler
kernel).

Setting, for each robot:

* **model error**: the controllers' nominal model is the URDF arm as
  shipped; the true plant carries 20 % more on the last link (its mass and
  rotational inertia times 1.2, centre of mass unchanged): an unmodelled
  payload.  CT-PD uses the nominal model; the NFN and NN use none, but the
  NFN's output-partition centres are placed from the nominal model by
  :func:`nfblocks.blocks.design.nfn_centres`: 5 per joint, evenly over the
  inverse-dynamics torque along the reference widened on each side by
  10 % of its range but at least 20 N m, the largest disturbance below,
  so that the partitions cover the torque the estimate must reach (the
  paper's hand-picked centres, too, reach far beyond the torque its
  reference needs);
* **reference**: ``qd_i = c_i + 0.4 sin(t + phase_i)`` rad (phase 0 on even,
  pi/2 on odd joints) about a bent pose ``c`` that keeps every joint at
  least 0.3 rad inside its URDF limits (checked); the arm starts on the
  reference;
* **controllers**: the NFN (first-order terms, Df = 1.5, the ideal law
  (24)) and Lewis's one-layer NN (F = 50), both with Kv = 20,
  Lambda = 5 and the robustifying term v = 300 e of the paper's section
  6.2; CT-PD with Kp = 100, Kv = 20 (and Kp = 400 with scenario 2's
  disturbance).  Without a disturbance the paper's scenario-1 pair, NFN
  and NN with v = 0, runs too;
* **disturbances**: none; scenario 2's ``tau_d = 20`` N m on every joint
  for the whole run; scenario 4's ``10 + 5 sin(18 pi t)`` N m on every
  joint for ``T/3 <= t < 2T/3`` (the paper's 10-20 s of its 30 s runs).
  The torques are the paper's, not scaled to the robots: 20 N m is above
  the Panda's wrist effort limits (12 N m), which nothing enforces here.

It prints, for each robot, the whole-run MSE of every run (per joint and
their sum, on the 0.01 s grid, as the paper's tables), the event-window
MSE, the peak torques against the URDF effort limits, and which of the
paper's claims hold on the robot, as measured.  It writes
``<robot>_tracking.png`` (joint angles with scenario 4's disturbance),
``<robot>_errors.png`` (tracking errors without a disturbance) and
``<robot>_torques.png`` (torques with scenario 4's disturbance) into the
output folder::

    python examples/robots_nfn.py [--robot ur5|panda|both] [--T 10]
                                  [--out DIR] [--backend auto]

``--out`` defaults to the current folder; ``--backend`` is passed to
:func:`nfblocks.simulate` for the NFN and NN runs.  It needs Pinocchio and
example-robot-data before 4.4 (``pip install pin 'example-robot-data<4.4'``);
without them it says so and stops.
"""

import argparse
import math
import os
import time
import warnings

import numpy as np

import nfblocks as nfb
from nfblocks.blocks.design import nfn_centres
from nfblocks.plotting import plot_errors, plot_torques, plot_tracking

ROBOTS = ('ur5', 'panda')
#: The bent pose the reference oscillates about (rad).
POSES = {'ur5': [0.0, -1.2, 1.5, -1.0, 1.4, 0.0],
         'panda': [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}
FINGERS = ('panda_finger_joint1', 'panda_finger_joint2')
AMPLITUDE = 0.4          # rad
CLEARANCE = 0.3          # rad, least distance of qd from a joint limit
PAYLOAD = 1.2            # true last-link mass / nominal
MIN_MARGIN = 20.0        # N m, least margin of the NFN centres
DT = 0.01                # s, the MSE grid
CONDITIONS = ('none', 'scenario 2', 'scenario 4')
#: The runs of each condition (labels; see build_loops).
RUNS = {'none': ('NFN', 'NN', 'CT-PD', 'NFN, v = 0', 'NN, v = 0'),
        'scenario 2': ('NFN', 'NN', 'CT-PD', 'CT-PD, Kp = 400'),
        'scenario 4': ('NFN', 'NN', 'CT-PD')}


def missing_dependency():
    """Why the robots cannot be loaded here ('' when they can)."""
    import importlib
    try:
        importlib.import_module('pinocchio')
        example_robot_data = importlib.import_module('example_robot_data')
    except ImportError as exc:
        return f'{exc}'
    if not hasattr(example_robot_data, 'load'):
        return 'example-robot-data 4.4 and later ship no load()'
    return ''


def load_robot(name):
    """``(nominal, true)`` SerialArms of robot ``name``: the URDF arm and
    the same arm with the last link's mass and inertia times 1.2."""
    import example_robot_data
    with warnings.catch_warnings():     # its loader uses a deprecated name
        warnings.simplefilter('ignore', DeprecationWarning)
        model = example_robot_data.load(name).model
    nominal = nfb.SerialArm.from_pinocchio(
        model, lock=list(FINGERS) if name == 'panda' else None)
    kp = nominal.kernel_params()
    scale = np.ones(nominal.n)
    scale[-1] = PAYLOAD
    true = nominal.replace(masses=kp['masses'] * scale,
                           inertias=kp['inertias'] * scale[:, None, None])
    return nominal, true


def reference(name, n):
    """The sinusoid about the robot's bent pose."""
    phase = np.pi / 2 * (np.arange(n) % 2)
    return nfb.sinusoid_reference(amplitude=AMPLITUDE, phase=phase,
                                  offset=POSES[name])


def reference_range(ref, n, T):
    """Least and largest ``qd`` of the reference over ``[0, max(T, 2 pi)]``
    (at least one period), each (n,)."""
    ts = np.linspace(0.0, max(T, 2 * np.pi), 2001)
    qd = np.array([ref.output(t, [], [])[:n] for t in ts])
    return qd.min(axis=0), qd.max(axis=0)


def check_limits(arm, ref, T):
    """Raise ValueError unless ``qd`` keeps :data:`CLEARANCE` from the
    arm's position limits; return the reference's range."""
    lo, hi = reference_range(ref, arm.n, T)
    lim = arm.position_limits
    bad = [arm.joint_names[i] for i in range(arm.n)
           if lo[i] < lim[i, 0] + CLEARANCE or hi[i] > lim[i, 1] - CLEARANCE]
    if bad:
        raise ValueError(f'the reference leaves the joint limits (less '
                         f'{CLEARANCE} rad) on {bad}')
    return lo, hi


def windows(T):
    """The event windows (s): scenario 2's MSE window (after the start-up,
    the paper's t >= 5 s of 30 s) and scenario 4's disturbance (the
    paper's 10-20 s of 30 s)."""
    return {'scenario 2': (T / 6, T), 'scenario 4': (T / 3, 2 * T / 3)}


def disturbance(condition, n, T):
    """The disturbance block of a condition (zero for 'none', so that every
    loop of one controller has the same structure)."""
    if condition == 'none':
        sig = nfb.Constant(0.0)
    elif condition == 'scenario 2':
        sig = nfb.Constant(20.0)
    else:
        t0, t1 = windows(T)['scenario 4']
        sig = nfb.Window(nfb.Constant(10.0) + nfb.Sinusoid(5.0, 18 * math.pi),
                         t0, t1)
    return nfb.disturbance(sig, n)


def build_loops(name, T, condition, nominal=None, true=None):
    """``{label: closed loop}`` of one robot and condition (labels of
    :data:`RUNS`)."""
    if nominal is None:
        nominal, true = load_robot(name)
    n = nominal.n
    ref = reference(name, n)
    check_limits(nominal, ref, T)
    centres = nfn_centres(nominal, ref, T, min_margin=MIN_MARGIN)
    y0 = ref.output(0.0, [], [])

    def plant():                       # starting on the reference
        return nfb.arm_plant(true, q0=y0[:n], dq0=y0[n:2 * n])

    def estimator(kind, v):
        est = nfb.nfn_estimator(centres, Df=1.5, modification=None) \
            if kind == 'NFN' else nfb.nn_estimator(n, 50.0)
        return nfb.closed_loop(plant(), est, ref,
                               disturbance=disturbance(condition, n, T),
                               robust=('linear', 300.0) if v else None,
                               Kv=20.0, Lambda=5.0)

    def ctpd(Kp):
        return nfb.closed_loop(plant(), nfb.ctpd_controller(nominal, Kp, 20.0),
                               ref, disturbance=disturbance(condition, n, T),
                               Lambda=5.0)

    make = {'NFN': lambda: estimator('NFN', True),
            'NN': lambda: estimator('NN', True),
            'CT-PD': lambda: ctpd(100.0),
            'CT-PD, Kp = 400': lambda: ctpd(400.0),
            'NFN, v = 0': lambda: estimator('NFN', False),
            'NN, v = 0': lambda: estimator('NN', False)}
    return {label: make[label]() for label in RUNS[condition]}


def _signal(resp, base, n):
    return resp.outputs[[resp.output_labels.index(f'{base}[{i}]')
                         for i in range(n)]]


def _mse(resp, n, window=None):
    e = _signal(resp, 'e', n)
    if window is not None:
        t = resp.time
        e = e[:, (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)]
    return np.mean(e ** 2, axis=1)


def compare(name, T=10.0, backend='auto', progress=False):
    """Run every condition and controller on robot ``name``.

    Returns
    -------
    dict
        ``{'robot', 'T', 'n', 'nominal', 'true', 'windows', 'runs'}`` with
        ``runs[condition][label] = {'response', 'mse', 'mse_window',
        'seconds', 'backend'}`` (``mse`` the whole-run MSE per joint,
        ``mse_window`` per window name).
    """
    nominal, true = load_robot(name)
    n = nominal.n
    timepts = np.linspace(0.0, T, max(int(round(T / DT)), 1) + 1)
    wins = windows(T)
    out = {'robot': name, 'T': float(T), 'n': n, 'nominal': nominal,
           'true': true, 'windows': wins, 'runs': {}}
    for cond in CONDITIONS:
        runs = out['runs'][cond] = {}
        for label, loop in build_loops(name, T, cond, nominal, true).items():
            be = backend
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter('ignore', nfb.BackendNotice)
                resp = nfb.simulate(
                    loop, timepts, backend=be,
                    progress=f'{name} {cond} {label}' if progress else False)
            runs[label] = {
                'response': resp, 'mse': _mse(resp, n),
                'mse_window': {w: _mse(resp, n, span)
                               for w, span in wins.items()},
                'seconds': time.perf_counter() - t0,
                'backend': resp.backend,
                'peak_tau': np.abs(_signal(resp, 'tau', n)).max(axis=1)}
    return out


def _row(label, values, width=18):
    return f'{label:<{width}}' + ''.join(f'{v:>10.3g}' for v in values) + \
        f'{np.sum(values):>11.3g}'


def mse_table(result, window=None):
    """The MSE table of :func:`compare`'s result as text: one block per
    condition, a row per run, the joints and their sum as columns
    (``window``: a window name of ``result['windows']``, else the whole
    run)."""
    n = result['n']
    head = f'{"":<18}' + ''.join(f'{"joint " + str(i + 1):>10}'
                                 for i in range(n)) + f'{"sum":>11}'
    lines = []
    for cond, runs in result['runs'].items():
        lines += [f'{cond}:', head]
        for label, r in runs.items():
            vals = r['mse'] if window is None else r['mse_window'][window]
            lines.append(_row(label, vals))
    return '\n'.join(lines)


def _fmt(values):
    return '[' + ', '.join(f'{v:.3g}' for v in values) + ']'


def _rise(result, cond, label, window):
    runs = result['runs']
    with_ = runs[cond][label]['mse_window'][window]
    without = runs['none'][label]['mse_window'][window]
    return with_ - without, with_, without


def claims(result):
    """The paper's claims of its section 6 judged on this robot: a list of
    ``{'claim', 'holds', 'evidence'}``.  The criteria are those of
    :mod:`nfblocks.paper.report` ("seriously affected, only slightly": the
    window-MSE rise over the undisturbed run is at least 5 times the NFN's
    on every joint), applied to every joint of the robot."""
    runs = result['runs']
    none = runs['none']
    out = []

    def add(claim, holds, evidence):
        out.append({'claim': claim, 'holds': bool(holds),
                    'evidence': evidence})

    for v, a, b in (('v = 0 (the paper\'s scenario 1)', 'NFN, v = 0',
                     'NN, v = 0'), ('v = 300 e', 'NFN', 'NN')):
        nf, nn = none[a]['mse'], none[b]['mse']
        better = int(np.sum(nf < nn))
        add(f'Without a disturbance the NFN tracks better than the '
            f'one-layer NN ({v}: lower MSE on every joint).',
            better == result['n'],
            f'whole-run MSE NFN {_fmt(nf)} (sum {nf.sum():.3g}) vs NN '
            f'{_fmt(nn)} (sum {nn.sum():.3g}); lower on {better} of '
            f'{result["n"]} joints.')
    w2 = 'scenario 2'
    ct, nf = none['CT-PD']['mse_window'][w2], none['NFN']['mse_window'][w2]
    better = int(np.sum(ct < nf))
    add('Without the disturbance CT-PD performs better than the NFN (here '
        'with a 20 % payload error on the last link, not the exact model).',
        better == result['n'],
        f'MSE over t >= {result["windows"][w2][0]:.3g} s: CT-PD {_fmt(ct)} '
        f'(sum {ct.sum():.3g}) vs NFN {_fmt(nf)} (sum {nf.sum():.3g}); '
        f'CT-PD lower on {better} of {result["n"]} joints.')
    for cond, what in (('scenario 2', 'tau_d = 20 N m (scenario 2)'),
                       ('scenario 4', '10 + 5 sin(18 pi t) N m on the '
                                      'middle third (scenario 4)')):
        d_ct, ct_w, _ = _rise(result, cond, 'CT-PD', cond)
        d_nf, nf_w, _ = _rise(result, cond, 'NFN', cond)
        ok = (d_ct >= 5 * np.maximum(d_nf, 0.0)) & (d_ct > 0)
        worst = int(np.argmax(d_ct)) + 1
        add(f'With {what} CT-PD is seriously affected, the NFN only '
            f'slightly.', bool(np.all(ok)),
            f'window MSE rise over the undisturbed run: CT-PD {_fmt(d_ct)} '
            f'(window MSE sum {ct_w.sum():.3g}), NFN {_fmt(d_nf)} (sum '
            f'{nf_w.sum():.3g}); CT-PD\'s rise >= 5x the NFN\'s on '
            f'{int(ok.sum())} of {result["n"]} joints; CT-PD\'s largest '
            f'rise is on joint {worst}'
            + (' (the paper: joint 2)' if cond == 'scenario 4' else '')
            + '.')
    s2 = runs['scenario 2']
    c100, c400 = (s2['CT-PD']['mse_window'][w2],
                  s2['CT-PD, Kp = 400']['mse_window'][w2])
    nfw = s2['NFN']['mse_window'][w2]
    add('With tau_d = 20 N m, Kp = 400 improves CT-PD, but the NFN stays '
        'better.', bool(np.all(c400 < c100) and np.all(nfw < c400)),
        f'window MSE: CT-PD Kp = 100 {_fmt(c100)} (sum {c100.sum():.3g}), '
        f'Kp = 400 {_fmt(c400)} (sum {c400.sum():.3g}), NFN {_fmt(nfw)} '
        f'(sum {nfw.sum():.3g}); Kp = 400 lower on '
        f'{int(np.sum(c400 < c100))}, NFN below it on '
        f'{int(np.sum(nfw < c400))} of {result["n"]} joints.')
    best = {cond: min(('NFN', 'NN', 'CT-PD'),
                      key=lambda k: runs[cond][k]['mse'].sum())
            for cond in CONDITIONS}
    add('The NFN has the lowest MSE of the three controllers (whole-run '
        'sum over the joints) in every condition.',
        all(b == 'NFN' for b in best.values()),
        'lowest: ' + ', '.join(f'{c}: {b}' for c, b in best.items()) + '.')
    return out


def report(result):
    """The text :func:`main` prints for one robot."""
    nominal = result['nominal']
    T = result['T']
    lines = [f'== {result["robot"]}: {result["n"]} joints, T = {T:g} s, '
             f'last link {nominal.kernel_params()["masses"][-1]:.4g} kg in '
             f'the model, {PAYLOAD:g}x in the plant ==',
             '', 'whole-run MSE (rad^2):', mse_table(result)]
    for w, (a, b) in result['windows'].items():
        lines += ['', f'MSE over {a:.3g} <= t <= {b:.3g} s ({w} window):',
                  mse_table(result, w)]
    lines += ['', 'peak |tau| / effort limit (largest joint), run time:']
    lim = nominal.effort_limits
    for cond, runs in result['runs'].items():
        for label, r in runs.items():
            ratio = r['peak_tau'] / lim
            lines.append(f'  {cond:<11} {label:<16} '
                         f'{ratio.max():6.2f} (joint {np.argmax(ratio) + 1})'
                         f'  {r["seconds"]:6.1f} s  {r["backend"]}')
    lines += ['', "the paper's claims on this robot:"]
    for c in claims(result):
        lines.append(f'  [{"holds" if c["holds"] else "does not hold"}] '
                     f'{c["claim"]}\n      {c["evidence"]}')
    return '\n'.join(lines)


def figures(result, out):
    """Write the three figures of one robot; return their paths."""
    name, runs = result['robot'], result['runs']
    three = ('NFN', 'NN', 'CT-PD')
    w4 = result['windows']['scenario 4']
    title = {'ur5': 'UR5', 'panda': 'Panda'}[name]
    figs = {
        'tracking': plot_tracking(
            {k: runs['scenario 4'][k]['response'] for k in three},
            f'{title}: tracking with the disturbance of scenario 4',
            window=w4, window_label='disturbance'),
        'errors': plot_errors(
            {k: runs['none'][k]['response'] for k in three},
            f'{title}: tracking errors, no disturbance'),
        'torques': plot_torques(
            {k: runs['scenario 4'][k]['response'] for k in three},
            f'{title}: torques with the disturbance of scenario 4',
            window=w4, window_label='disturbance'),
    }
    paths = []
    for kind, fig in figs.items():
        path = os.path.join(out, f'{name}_{kind}.png')
        fig.savefig(path, dpi=80)
        paths.append(path)
    return paths


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().partition('\n')[0])
    ap.add_argument('--robot', choices=ROBOTS + ('both',), default='both',
                    help='the robot(s) to run (default both)')
    ap.add_argument('--T', type=float, default=10.0,
                    help='horizon (s), default 10; scenario 4 disturbs the '
                         'middle third')
    ap.add_argument('--out', default='.',
                    help='folder for the figures (default: the current one)')
    ap.add_argument('--backend', default='auto',
                    help="nfblocks.simulate's backend of the NFN and NN runs "
                         "(default auto)")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.T) and args.T >= 0.1):
        ap.error(f'--T must be at least 0.1 s, got {args.T:g}')
    why = missing_dependency()
    if why:
        print(f'this example needs Pinocchio and example-robot-data < 4.4 '
              f'(pip install pin "example-robot-data<4.4"): {why}')
        return None
    os.makedirs(args.out, exist_ok=True)
    results = {}
    for name in (ROBOTS if args.robot == 'both' else (args.robot,)):
        t0 = time.perf_counter()
        results[name] = result = compare(name, args.T, args.backend)
        print(report(result))
        for path in figures(result, args.out):
            print('wrote', path)
        print(f'{name}: {time.perf_counter() - t0:.1f} s\n')
    return results


if __name__ == '__main__':
    main()
