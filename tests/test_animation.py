"""The arm in motion (nfblocks._animation) and the forward kinematics it
draws with (PlanarArm.joint_positions).

The positions a frame shows are checked against forward kinematics
written out here, in closed form (sums of cos / sin of the cumulative
joint angles), and the kinematics against the dynamics kernels: the
inertia ``M = sum_k m_k J_k^T J_k`` and gravity ``G = dP/dq`` with ``P = g
sum_k m_k y_k``, whose tip Jacobians ``J_k`` are taken here by central
differences of ``joint_positions``."""

import gc
import math
import os
import warnings
from fractions import Fraction

import control as ct
import numpy as np
import pytest
from matplotlib import animation
from PIL import Image

import nfblocks as nfb
from nfblocks._animation import animate_arm, plot_arm

#: matplotlib warns when an animation never drawn is garbage collected;
#: the tests make many only to inspect their frames (draw_frame)
UNDRAWN = 'Animation was deleted without rendering'
pytestmark = pytest.mark.filterwarnings(f'ignore:{UNDRAWN}:UserWarning')


@pytest.fixture(autouse=True)
def _undrawn_animations_collected():
    yield
    with warnings.catch_warnings():
        warnings.filterwarnings('ignore', UNDRAWN, UserWarning)
        gc.collect()

TWO = nfb.TwoLinkArm(m1=1.0, m2=1.5, a1=1.0, a2=0.6)
THREE = nfb.ThreeLinkArm(m=(1.0, 0.8, 0.5), a=(1.0, 0.7, 0.4))


def closed_form(lengths, q):
    """Base, joints and tip of a planar chain: link j at the absolute
    angle q_0 + ... + q_j."""
    th = np.cumsum(q)
    x = np.concatenate([[0.0], np.cumsum(lengths * np.cos(th))])
    y = np.concatenate([[0.0], np.cumsum(lengths * np.sin(th))])
    return np.column_stack([x, y])


def ctpd_run(arm, T):
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm))
    return nfb.simulate(loop, T, backend='scheduled')


@pytest.fixture(scope='module')
def runs():
    """A CT-PD run of a two-link and of a three-link arm (both start at
    q = 0, off the reference, so the arms move)."""
    return {2: (TWO, ctpd_run(TWO, 1.0)), 3: (THREE, ctpd_run(THREE, 0.6))}


def trace(resp, name):
    return np.asarray(resp.outputs[resp.output_labels.index(name)])


def at(resp, base, n, t):
    """Joint values ``base[i]`` at time t, linearly interpolated."""
    return np.array([np.interp(t, resp.time, trace(resp, f'{base}[{i}]'))
                     for i in range(n)])


def artist(anim_or_fig, gid):
    fig = getattr(anim_or_fig, 'figure', anim_or_fig)
    found = [a for a in fig.axes[0].get_children() if a.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


# ------------------------------------------------------------ kinematics

@pytest.mark.parametrize('arm', [TWO, THREE, nfb.PlanarArm(
    [1.0, 2.0, 0.5, 0.3, 1.2], [0.9, 0.5, 0.4, 0.3, 0.2])],
    ids=['2 links', '3 links', '5 links'])
def test_joint_positions_are_the_closed_form(arm):
    rng = np.random.default_rng(arm.n)
    lengths = np.array(arm.lengths)
    batch = rng.uniform(-np.pi, np.pi, (7, arm.n))
    P = arm.joint_positions(batch)
    assert P.shape == (7, arm.n + 1, 2)
    for q, p in zip(batch, P):
        np.testing.assert_allclose(p, closed_form(lengths, q), atol=1e-13)
        np.testing.assert_array_equal(arm.joint_positions(q), p)
    # the reach: fully stretched along a direction at angle 0.3
    stretched = arm.joint_positions(np.r_[0.3, np.zeros(arm.n - 1)])[-1]
    np.testing.assert_allclose(stretched, lengths.sum() * np.array(
        [math.cos(0.3), math.sin(0.3)]), atol=1e-13)


@pytest.mark.parametrize('arm', [TWO, THREE], ids=['2 links', '3 links'])
def test_tip_jacobians_of_joint_positions_give_the_kernels_dynamics(arm):
    """Central differences of joint_positions give the tip Jacobians J_k;
    the inertia kernel's M must be sum_k m_k J_k^T J_k, and the gravity
    kernel's G the gradient of g sum_k m_k y_k (y up, gravity down)."""
    rng = np.random.default_rng(10 + arm.n)
    m = np.array(arm.masses)
    h = 1e-6
    for q in rng.uniform(-np.pi, np.pi, (5, arm.n)):
        J = np.empty((arm.n, 2, arm.n))        # tip k, (x, y), joint j
        for j in range(arm.n):
            dq = np.zeros(arm.n)
            dq[j] = h
            J[:, :, j] = (arm.joint_positions(q + dq)[1:]
                          - arm.joint_positions(q - dq)[1:]) / (2 * h)
        M = sum(m[k] * J[k].T @ J[k] for k in range(arm.n))
        np.testing.assert_allclose(arm.inertia(q), M, rtol=1e-8, atol=1e-8)
        y = arm.joint_positions(q)[1:, 1]
        assert arm.potential(q) == pytest.approx(arm.g * m @ y, rel=1e-12)
        G = arm.g * np.einsum('k,kj->j', m, J[:, 1, :])
        np.testing.assert_allclose(arm.gravity(q), G, rtol=1e-7, atol=1e-7)


def test_joint_positions_bad_input():
    with pytest.raises(ValueError, match=r'shape \(2,\) or \(K, 2\)'):
        TWO.joint_positions([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match='got shape'):
        TWO.joint_positions(np.zeros((2, 2, 2)))
    with pytest.raises(TypeError, match='q must be an array of 2'):
        TWO.joint_positions(['a', 'b'])


# ------------------------------------------------------------ the GIF

@pytest.mark.parametrize('T, fps, speed', [
    (1.0, 10, 1.0),        # a frame every 0.1 s: 0, 0.1, ..., 1.0
    (1.0, 10, 2.5),        # every 0.25 s: 0, 0.25, 0.5, 0.75, 1.0
    (1.0, 4, 1.5),         # every 0.375 s: 0, 0.375, 0.75 (1.125 > T)
    (0.6, 20, 0.5),        # every 0.025 s, off the 0.01 s grid
])
def test_gif_has_one_frame_per_speed_over_fps_simulated_seconds(
        runs, tmp_path, T, fps, speed):
    arm, resp = runs[2] if T == 1.0 else runs[3]
    assert resp.time[-1] == pytest.approx(T)
    step = Fraction(speed).limit_denominator() / fps
    expected = math.floor(Fraction(T).limit_denominator() / step) + 1
    path = tmp_path / 'arm.gif'
    anim = animate_arm(resp, arm, path=path, fps=fps, speed=speed)
    np.testing.assert_allclose(anim.times, float(step) * np.arange(expected),
                               atol=1e-12)
    with Image.open(path) as im:
        assert im.format == 'GIF'
        assert im.n_frames == expected
        assert im.info['duration'] == int(1000 / fps)
    assert os.listdir(tmp_path) == ['arm.gif']       # no temporary left


@pytest.mark.parametrize('n', [2, 3])
def test_drawn_arm_is_the_forward_kinematics_of_the_frames_q(runs, n):
    arm, resp = runs[n]
    lengths = np.array(arm.lengths)
    anim = animate_arm(resp, arm, fps=27, speed=1.0)   # frames off the grid
    assert anim.times[1] == pytest.approx(1 / 27)
    for k in (0, 1, 5, len(anim.times) // 2, len(anim.times) - 1):
        t = anim.times[k]
        anim.draw_frame(k)
        q = at(resp, 'q', n, t)
        expected = closed_form(lengths, q)
        drawn = artist(anim, 'arm').get_xydata()
        np.testing.assert_allclose(drawn, expected, atol=1e-12)
        # the trail ends at the tip, the desired marker at qd's tip
        np.testing.assert_allclose(artist(anim, 'trail').get_xydata()[-1],
                                   expected[-1], atol=1e-12)
        np.testing.assert_allclose(
            artist(anim, 'desired_tip').get_xydata()[0],
            closed_form(lengths, at(resp, 'qd', n, t))[-1], atol=1e-12)
        assert artist(anim, 'time').get_text() == f't = {t:.2f} s'


@pytest.mark.parametrize('n', [2, 3])
def test_desired_path_is_the_forward_kinematics_of_qd(runs, n):
    arm, resp = runs[n]
    lengths = np.array(arm.lengths)
    anim = animate_arm(resp, arm, frames=3)
    path = artist(anim, 'desired_path').get_xydata()
    qd = np.column_stack([trace(resp, f'qd[{i}]') for i in range(n)])
    assert path.shape == (len(resp.time), 2)
    np.testing.assert_allclose(
        path, [closed_form(lengths, q)[-1] for q in qd], atol=1e-12)
    # the reference moves: the path is not a point
    assert np.ptp(path, axis=0).max() > 0.1
    no_desired = animate_arm(resp, arm, frames=3, desired=False)
    gids = {a.get_gid() for a in no_desired.figure.axes[0].get_children()}
    assert 'arm' in gids and not gids & {'desired_path', 'desired_tip'}


def test_trail_covers_the_last_trail_seconds(runs):
    arm, resp = runs[2]
    anim = animate_arm(resp, arm, frames=[0.9], trail=0.25)
    anim.draw_frame(0)
    tips = arm.joint_positions(np.column_stack(
        [trace(resp, f'q[{i}]') for i in range(2)]))[:, -1]
    past = (resp.time >= 0.9 - 0.25) & (resp.time < 0.9)
    np.testing.assert_allclose(artist(anim, 'trail').get_xydata()[:-1],
                               tips[past], atol=1e-12)
    whole = animate_arm(resp, arm, frames=[0.9], trail=None)
    whole.draw_frame(0)
    assert len(artist(whole, 'trail').get_xydata()) == \
        np.count_nonzero(resp.time < 0.9) + 1
    none = animate_arm(resp, arm, frames=[0.9], trail=0)
    none.draw_frame(0)
    assert len(artist(none, 'trail').get_xydata()) == 1


def test_limits_are_the_reach_and_aspect_equal(runs):
    for n in (2, 3):
        arm, resp = runs[n]
        ax = animate_arm(resp, arm, frames=2).figure.axes[0]
        reach = sum(arm.lengths)
        for lim in (ax.get_xlim(), ax.get_ylim()):
            assert lim[0] == pytest.approx(-1.1 * reach)
            assert lim[1] == pytest.approx(1.1 * reach)
        assert ax.get_aspect() == 1.0


def test_frames_as_a_count_or_as_times(runs):
    arm, resp = runs[2]
    anim = animate_arm(resp, arm, frames=5)
    np.testing.assert_allclose(anim.times, [0.0, 0.25, 0.5, 0.75, 1.0])
    anim = animate_arm(resp, arm, frames=[0.005, 0.5])
    np.testing.assert_allclose(anim.times, [0.005, 0.5])
    with pytest.raises(ValueError, match='within'):
        animate_arm(resp, arm, frames=[0.5, 1.5])
    with pytest.raises(ValueError, match='>= 1'):
        animate_arm(resp, arm, frames=0)


def test_saving_leaves_the_figure_as_it_was(runs, tmp_path):
    """The still parts are hidden while the frames are written (they are
    drawn once, as a backdrop image): afterwards everything is back."""
    arm, resp = runs[2]
    anim = animate_arm(resp, arm, frames=3)
    fig = anim.figure
    before = [(a, a.get_visible()) for a in
              [fig.patch, *fig.axes[0].get_children()]]
    again = animate_arm(resp, arm, frames=3, path=tmp_path / 'a.gif')
    assert again.figure.artists == []           # the backdrop is removed
    after = [(a.get_gid(), a.get_visible()) for a in
             [again.figure.patch, *again.figure.axes[0].get_children()]]
    assert [v for _, v in after] == [v for _, v in before]
    # the same animation saved twice gives the same frames
    anim2 = animate_arm(resp, arm, frames=3, path=tmp_path / 'b.gif')
    anim2.save(tmp_path / 'c.gif', writer=animation.PillowWriter(fps=20))
    with Image.open(tmp_path / 'b.gif') as b, \
            Image.open(tmp_path / 'c.gif') as c:
        assert b.n_frames == c.n_frames == 3


def test_an_interrupted_save_keeps_the_old_file(runs, tmp_path,
                                                monkeypatch):
    arm, resp = runs[2]
    path = tmp_path / 'arm.gif'
    path.write_bytes(b'old animation')
    calls = []

    def interrupted(self, **kwargs):
        calls.append(1)
        raise KeyboardInterrupt
    monkeypatch.setattr(animation.PillowWriter, 'grab_frame', interrupted)
    with pytest.raises(KeyboardInterrupt):     # not Pillow's IndexError
        animate_arm(resp, arm, path=path, frames=4)
    assert calls == [1]
    assert path.read_bytes() == b'old animation'
    assert os.listdir(tmp_path) == ['arm.gif']


# ------------------------------------------------------------ refusals

@pytest.mark.skipif(animation.writers.is_available('ffmpeg'),
                    reason='ffmpeg is installed')
def test_mp4_without_ffmpeg_is_a_clear_error(runs, tmp_path):
    arm, resp = runs[2]
    with pytest.raises(RuntimeError, match=r'\.mp4 needs ffmpeg, which is '
                       r'not installed.*write a \.gif instead'):
        animate_arm(resp, arm, path=tmp_path / 'arm.mp4')
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize('name', ['arm.png', 'arm.avi', 'arm', 'arm.gif.txt'])
def test_other_suffixes_are_refused(runs, tmp_path, name):
    arm, resp = runs[2]
    with pytest.raises(ValueError, match=r'path must end in \.gif or \.mp4'):
        animate_arm(resp, arm, path=tmp_path / name)
    assert os.listdir(tmp_path) == []


def test_response_without_joint_angles_is_refused(runs):
    arm, resp = runs[2]
    t = resp.time
    errors_only = ct.TimeResponseData(
        t, np.vstack([trace(resp, 'e[0]'), trace(resp, 'e[1]')]),
        output_labels=['e[0]', 'e[1]'], issiso=False)
    with pytest.raises(ValueError, match=r"no joint angles: no outputs "
                       r"q\[0\]..q\[1\] and no states plant_q\[0\]"
                       r"..plant_q\[1\] or q\[0\]..q\[1\]; its outputs are "
                       r"\[e\[0\], e\[1\]\]"):
        animate_arm(errors_only, arm)
    with pytest.raises(ValueError, match='has 2 joint angles q'):
        animate_arm(resp, THREE)          # a two-link run, three links
    with pytest.raises(TypeError, match='model must be a PlanarArm'):
        animate_arm(resp, 'arm')
    with pytest.raises(TypeError, match='response must be a control'):
        animate_arm(resp.outputs, arm)
    for kw, exc, text in [({'fps': 0}, ValueError, 'fps must be'),
                          ({'speed': -1}, ValueError, 'speed must be'),
                          ({'fps': 'fast'}, TypeError, 'fps must be'),
                          ({'trail': -1.0}, ValueError, 'trail must be'),
                          ({'dpi': math.nan}, ValueError, 'dpi must be')]:
        with pytest.raises(exc, match=text):
            animate_arm(resp, arm, **kw)


def test_joint_angles_from_the_plant_states(runs):
    """A loop that does not output q: the plant's states plant_q[i]; a
    plant run alone: its states q[i]."""
    arm = TWO
    loop = nfb.closed_loop(nfb.arm_plant(arm), nfb.ctpd_controller(arm),
                           outputs=['e[0]', 'e[1]'])
    resp = nfb.simulate(loop, 0.3, backend='scheduled')
    assert not any(s.startswith('q[') for s in resp.output_labels)
    anim = animate_arm(resp, arm, frames=[0.2])
    anim.draw_frame(0)
    q = [np.interp(0.2, resp.time, resp.states[resp.state_labels.index(
        f'plant_q[{i}]')]) for i in range(2)]
    np.testing.assert_allclose(artist(anim, 'arm').get_xydata(),
                               closed_form(np.array(arm.lengths), q),
                               atol=1e-12)
    gids = {a.get_gid() for a in anim.figure.axes[0].get_children()}
    assert 'desired_path' not in gids               # no qd outputs
    states = ct.TimeResponseData(
        resp.time, np.zeros((1, len(resp.time))), resp.states[:2],
        output_labels=['y'], state_labels=['q[0]', 'q[1]'], issiso=False)
    anim = animate_arm(states, arm, frames=[0.2])
    anim.draw_frame(0)
    np.testing.assert_allclose(artist(anim, 'arm').get_xydata(),
                               closed_form(np.array(arm.lengths), q),
                               atol=1e-12)


# ------------------------------------------------------------ one instant

def test_plot_arm_draws_one_instant_and_saves_it(runs, tmp_path):
    import matplotlib.pyplot as plt
    arm, resp = runs[3]
    fig = plot_arm(resp, arm, 0.45, path=tmp_path / 'frame.png',
                   title='three links')
    try:
        np.testing.assert_allclose(
            artist(fig, 'arm').get_xydata(),
            closed_form(np.array(arm.lengths), at(resp, 'q', 3, 0.45)),
            atol=1e-12)
        assert fig.axes[0].get_title() == 'three links'
    finally:
        plt.close(fig)
    with Image.open(tmp_path / 'frame.png') as im:
        assert im.format == 'PNG'
    assert os.listdir(tmp_path) == ['frame.png']
    last = plot_arm(resp, arm)                       # default: the end
    try:
        assert artist(last, 'time').get_text() == \
            f't = {resp.time[-1]:.2f} s'
    finally:
        plt.close(last)
    with pytest.raises(ValueError, match=r"t must be within the response's "
                       r"0..0.6 s"):
        plot_arm(resp, arm, 0.7)
    with pytest.raises(TypeError, match='t must be a time'):
        plot_arm(resp, arm, '0.3')
