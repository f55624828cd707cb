"""SerialArm: URDF robots through Pinocchio, and the numba serial kernels.

Checked: a two-link point-mass URDF is exactly the planar ``TwoLinkArm``;
on the UR5 and the Panda (example-robot-data) the inertia matrix is
symmetric positive definite, ``Mdot - 2 Vm`` is skew, forward and inverse
dynamics invert each other, the free frictionless arm conserves energy, the
numba kernels equal Pinocchio's algorithms, and the analytic Jacobians equal
central differences; the UR5 plant runs in an NFN loop with the compiled
and scheduled backends to the same states; models and plant blocks pickle.
The tests that need Pinocchio (``pip install pin``) or example-robot-data
skip without them.
"""

import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import nfblocks as nfb
from nfblocks.models import serial_kernels as sk
from nfblocks.blocks.plant import plant_model
from nfblocks.models.serial import KERNEL_PARAMS


# example-robot-data 4.3's loader uses an attribute Pinocchio deprecates
pytestmark = pytest.mark.filterwarnings(
    'ignore::DeprecationWarning:example_robot_data')


@pytest.fixture(scope='module')
def pin():
    return pytest.importorskip('pinocchio')


@pytest.fixture(scope='module')
def erd(pin):
    mod = pytest.importorskip('example_robot_data')
    if not hasattr(mod, 'load'):         # 4.4 and later ship no loader
        pytest.skip('example_robot_data has no load() (needs < 4.4)')
    return mod


# ---------------------------------------------------------------------------
# a two-link point-mass arm, as a URDF
# ---------------------------------------------------------------------------

M1, M2, A1, A2, G = 1.3, 0.7, 0.9, 0.6, 9.8


def two_link_urdf(damping=0.0, friction=0.0):
    """Point masses at the link tips, zero rotational inertia, revolute z
    axes; with gravity along -y, the angles are TwoLinkArm's (the first
    from the horizontal x axis, y up)."""
    def link(name, mass, length):
        return f'''
  <link name="{name}">
    <inertial>
      <origin xyz="{length} 0 0" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>'''

    def joint(name, parent, child, x):
        return f'''
  <joint name="{name}" type="revolute">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{x} 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="2.5" effort="40" velocity="6"/>
    <dynamics damping="{damping}" friction="{friction}"/>
  </joint>'''
    return ('<?xml version="1.0"?>\n<robot name="two_link">\n'
            '  <link name="base"/>'
            + joint('shoulder', 'base', 'link1', 0.0) + link('link1', M1, A1)
            + joint('elbow', 'link1', 'link2', A1) + link('link2', M2, A2)
            + '\n</robot>\n')


def _states(rng, n, k=20):
    return [(rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n),
             rng.uniform(-5, 5, n), rng.uniform(-1, 1, n)) for _ in range(k)]


@pytest.mark.parametrize('fric', [None, (0.4, 0.3)])
def test_two_link_urdf_is_the_planar_arm(pin, rng, fric):
    urdf = two_link_urdf(*(fric or (0.0, 0.0)))
    arm = nfb.SerialArm.from_urdf(urdf, g=(0.0, -G, 0.0))
    ref = nfb.TwoLinkArm(M1, M2, A1, A2, G, friction=None if fric is None
                         else nfb.Friction(fric[0], fric[1], 1e-2))
    assert arm.n == 2 and arm.joint_kinds == ('revolute', 'revolute')
    kp, kr = arm.kernel_params(), ref.kernel_params()
    for key in ('viscous', 'coulomb', 'smoothing'):
        np.testing.assert_array_equal(kp[key], kr[key])
    for q, dq, tau, td in _states(rng, 2):
        ddq = ref.forward_dynamics(q, dq, tau, td)
        for got, want in (
                (arm.inertia(q), ref.inertia(q)),
                (arm.coriolis(q, dq) @ dq, ref.coriolis(q, dq) @ dq),
                (arm.gravity(q), ref.gravity(q)),
                (arm.friction(dq), ref.friction(dq)),
                (arm.bias(q, dq), ref.bias(q, dq)),
                (arm.forward_dynamics(q, dq, tau, td), ddq),
                (arm.inverse_dynamics(q, dq, ddq), ref.inverse_dynamics(
                    q, dq, ddq)),
                (arm.potential(q), ref.potential(q)),
                (arm.energy(q, dq), ref.energy(q, dq))):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_two_link_urdf_limits_names_and_gravity(pin):
    arm = nfb.SerialArm.from_urdf(two_link_urdf())
    assert arm.name == 'two_link'
    assert arm.joint_names == ('shoulder', 'elbow')
    np.testing.assert_array_equal(arm.position_limits,
                                  [[-3.0, 2.5], [-3.0, 2.5]])
    np.testing.assert_array_equal(arm.velocity_limits, [6.0, 6.0])
    np.testing.assert_array_equal(arm.effort_limits, [40.0, 40.0])
    assert arm.friction_model is None
    assert arm.g == (0.0, 0.0, -9.81)          # Pinocchio's default
    # a magnitude keeps the direction; gravity along z is orthogonal to
    # the plane of motion, so it makes no torque
    assert arm.replace(g=3.0).g == (0.0, 0.0, -3.0)
    np.testing.assert_array_equal(arm.gravity([0.3, 0.2]), [0.0, 0.0])
    side = arm.replace(g=(0.0, -G, 0.0))
    assert side.gravity([0.0, 0.0])[0] == pytest.approx(
        (M1 + M2) * G * A1 + M2 * G * A2, abs=1e-12)
    assert side != arm and side == arm.replace(g=(0.0, -G, 0.0))
    with pytest.raises(ValueError, match='3-vector'):
        arm.replace(g=[1.0, 2.0])


def test_refuses_joints_that_are_not_1dof(pin):
    urdf = two_link_urdf().replace(
        '<joint name="elbow" type="revolute">',
        '<joint name="elbow" type="continuous">')
    with pytest.raises(ValueError, match="joint 'elbow'.*continuous"):
        nfb.SerialArm.from_urdf(urdf)
    free = pin.buildModelFromXML(two_link_urdf(), pin.JointModelFreeFlyer())
    with pytest.raises(ValueError, match="joint 'root_joint'.*FreeFlyer"):
        nfb.SerialArm.from_pinocchio(free)
    with pytest.raises(FileNotFoundError):
        nfb.SerialArm.from_urdf('/no/such/robot.urdf')
    with pytest.raises(ValueError, match="no joint 'wrist'"):
        nfb.SerialArm.from_urdf(two_link_urdf(), lock=['wrist'])


def test_prismatic_and_unaligned_joints_match_pinocchio(pin, rng):
    """A URDF with a prismatic joint, a tilted revolute axis and rotated
    placements, checked against Pinocchio's own algorithms."""
    urdf = textwrap.dedent('''\
        <robot name="mixed">
          <link name="base"/>
          <joint name="slide" type="prismatic">
            <parent link="base"/><child link="a"/>
            <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.5"/>
            <axis xyz="0 1 0"/>
            <limit lower="-1" upper="1" effort="100" velocity="1"/>
          </joint>
          <link name="a"><inertial><origin xyz="0.05 0.1 -0.2"
            rpy="0.1 0.2 0.3"/><mass value="2.0"/>
            <inertia ixx="0.1" ixy="0.01" ixz="0.02" iyy="0.2" iyz="0.03"
                     izz="0.3"/></inertial></link>
          <joint name="tilt" type="revolute">
            <parent link="a"/><child link="b"/>
            <origin xyz="0.4 0 0.1" rpy="-0.4 0.1 0.2"/>
            <axis xyz="0.3 -0.5 0.8"/>
            <limit lower="-2" upper="2" effort="10" velocity="3"/>
          </joint>
          <link name="b"><inertial><origin xyz="0.3 0.02 0.01"/>
            <mass value="1.0"/><inertia ixx="0.05" ixy="0" ixz="0"
            iyy="0.04" iyz="0" izz="0.03"/></inertial></link>
          <joint name="roll" type="revolute">
            <parent link="b"/><child link="c"/>
            <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="-1 0 0"/>
            <limit lower="-2" upper="2" effort="10" velocity="3"/>
          </joint>
          <link name="c"><inertial><origin xyz="0.1 0.1 0"/>
            <mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0"
            iyy="0.01" iyz="0" izz="0.02"/></inertial></link>
        </robot>''')
    model = pin.buildModelFromXML(urdf)
    arm = nfb.SerialArm.from_pinocchio(model)
    assert arm.joint_kinds == ('prismatic', 'revolute', 'revolute')
    _check_against_pinocchio(pin, arm, model, rng, 1e-12)


def test_branched_tree_matches_pinocchio(pin, rng):
    """Two joints on the same parent (a tree, not a chain): the inertia
    entries between the branches are zero, every algorithm matches
    Pinocchio, and nothing is read from uninitialised memory (run twice
    after filling the heap with NaN-valued arrays)."""
    def link(name, mass, com):
        return (f'<link name="{name}"><inertial><origin xyz="{com}"/>'
                f'<mass value="{mass}"/><inertia ixx="0.02" ixy="0.001" '
                f'ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial></link>')

    def joint(name, parent, child, xyz, axis):
        return (f'<joint name="{name}" type="revolute"><parent link='
                f'"{parent}"/><child link="{child}"/><origin xyz="{xyz}" '
                f'rpy="0.1 0.2 0.3"/><axis xyz="{axis}"/><limit lower="-2" '
                f'upper="2" effort="10" velocity="3"/></joint>')

    urdf = ('<robot name="tree"><link name="base"/>'
            + joint('trunk', 'base', 'a', '0 0 0.1', '0 0 1')
            + link('a', 2.0, '0.1 0 0')
            + joint('left', 'a', 'b', '0.3 0.1 0', '0 1 0')
            + link('b', 1.0, '0.2 0 0.05')
            + joint('right', 'a', 'c', '0.3 -0.1 0', '1 0 0')
            + link('c', 0.7, '0 0.2 0') + '</robot>')
    model = pin.buildModelFromXML(urdf)
    arm = nfb.SerialArm.from_pinocchio(model)
    for _ in range(2):
        junk = [np.full((3, 3), np.nan) for _ in range(50)]
        del junk
        q = rng.uniform(-1, 1, 3)
        M = arm.inertia(q)
        assert np.all(np.isfinite(M))
        assert M[1, 2] == 0.0 and M[2, 1] == 0.0    # branches do not couple
    _check_against_pinocchio(pin, arm, model, rng, 1e-12)


# ---------------------------------------------------------------------------
# UR5 and Panda
# ---------------------------------------------------------------------------

FINGERS = ['panda_finger_joint1', 'panda_finger_joint2']


def _robot(pin, erd, name):
    """``(SerialArm, the pinocchio.Model it was built from)``."""
    model = erd.load(name).model
    if name == 'panda':
        ids = [model.getJointId(f) for f in FINGERS]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return nfb.SerialArm.from_pinocchio(model), model


@pytest.fixture(scope='module', params=['ur5', 'panda'])
def robot(request, pin, erd):
    return _robot(pin, erd, request.param)


def _check_against_pinocchio(pin, arm, model, rng, tol):
    data = model.createData()
    n = arm.n
    err = 0.0
    for q, dq, tau, td in _states(rng, n):
        F = arm.friction(dq)
        Mp = pin.crba(model, data, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        ddq_p = pin.aba(model, data, q, dq, tau - td - F)
        pairs = [
            (arm.inertia(q), Mp),
            (arm.gravity(q), pin.computeGeneralizedGravity(model, data, q)),
            (arm.bias(q, dq), pin.nonLinearEffects(model, data, q, dq) + F),
            (arm.forward_dynamics(q, dq, tau, td), ddq_p),
            (arm.inverse_dynamics(q, dq, ddq_p),
             pin.rnea(model, data, q, dq, ddq_p) + F),
            (arm.potential(q), pin.computePotentialEnergy(model, data, q)),
            (arm.coriolis(q, dq),
             pin.computeCoriolisMatrix(model, data, q, dq))]
        for got, want in pairs:
            want = np.asarray(want)
            err = max(err, np.abs(got - want).max()
                      / max(1.0, np.abs(want).max()))
    assert err < tol, err
    return err


def test_robot_joints_and_limits(robot):
    arm, model = robot
    assert arm.n == model.nv == (6 if arm.name.startswith('ur5') else 7)
    assert set(arm.joint_kinds) == {'revolute'}
    assert isinstance(arm, nfb.Manipulator)
    np.testing.assert_array_equal(arm.position_limits[:, 0],
                                  model.lowerPositionLimit)
    np.testing.assert_array_equal(arm.position_limits[:, 1],
                                  model.upperPositionLimit)
    assert np.all(arm.effort_limits > 0) and np.all(
        np.isfinite(arm.effort_limits))


def test_from_urdf_file_with_locked_fingers_is_the_reduced_panda(pin, erd):
    import pathlib
    path = pathlib.Path(erd.load('panda').urdf)
    arm = nfb.SerialArm.from_urdf(path, lock=FINGERS)
    assert arm == _robot(pin, erd, 'panda')[0]
    assert arm.n == 7 and 'panda_finger_joint1' not in arm.joint_names
    # panda_finger_joint2 mimics panda_finger_joint1: refused unless locked
    with pytest.raises(ValueError, match="joint 'panda_finger_joint2' "
                                         "mimics joint 'panda_finger_joint1'"):
        nfb.SerialArm.from_urdf(path.read_text())
    whole = nfb.SerialArm.from_urdf(path.read_text(), lock=FINGERS[1:])
    assert whole.n == 8 and whole.joint_kinds[7:] == ('prismatic',)
    held = nfb.SerialArm.from_urdf(path, lock={FINGERS[0]: 0.04,
                                               FINGERS[1]: 0.04})
    q = np.full(7, 0.3)
    assert not np.allclose(held.inertia(q), arm.inertia(q), rtol=0,
                           atol=1e-9)


def test_robot_kernels_equal_pinocchio(pin, robot, rng):
    """The numba kernels (M, G, bias, forward and inverse dynamics,
    potential) against Pinocchio's algorithms on the model as parsed,
    friction included: measured about 1e-14 relative."""
    arm, model = robot
    _check_against_pinocchio(pin, arm, model, rng, 1e-10)


@pytest.mark.skipif(not sk.JITTED, reason='numba is not installed')
def test_jitted_kernels_equal_their_python(robot, rng):
    arm, _ = robot
    args = tuple(arm.kernel_params()[k] for k in KERNEL_PARAMS)
    q, dq, tau, td = rng.uniform(-2, 2, (4, arm.n))
    for fn in (sk.forward_dynamics, sk.inverse_dynamics):
        a, b = np.empty(arm.n), np.empty(arm.n)
        x3 = (q, dq, tau, td) if fn is sk.forward_dynamics else (q, dq, tau)
        fn(*x3, *args, a)
        fn.py_func(*x3, *args, b)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_robot_inertia_is_spd_and_skew_property(robot, rng):
    arm, _ = robot
    h = 1e-6
    for q, dq, _, _ in _states(rng, arm.n, 10):
        M = arm.inertia(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        Mdot = (arm.inertia(q + h * dq) - arm.inertia(q - h * dq)) / (2 * h)
        S = Mdot - 2 * arm.coriolis(q, dq)
        # measured about 2e-9 relative (the central difference's error)
        assert np.abs(S + S.T).max() < 1e-8 * np.abs(Mdot).max()


def test_robot_forward_inverse_round_trip(robot, rng):
    arm, _ = robot
    for q, dq, tau, td in _states(rng, arm.n):
        ddq = arm.forward_dynamics(q, dq, tau, td)
        back = arm.inverse_dynamics(q, dq, ddq) + td
        np.testing.assert_allclose(back, tau, rtol=0,
                                   atol=1e-11 * max(1.0, np.abs(tau).max()))


def test_robot_free_arm_conserves_energy(robot):
    from scipy.integrate import solve_ivp
    arm, _ = robot
    free = arm.replace(friction=None)
    n = free.n
    rng = np.random.default_rng(5)
    x0 = np.r_[rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)]
    zero = np.zeros(n)

    def rhs(t, x):
        return np.r_[x[n:], free.forward_dynamics(x[:n], x[n:], zero)]

    sol = solve_ivp(rhs, (0.0, 5.0), x0, method='DOP853', rtol=1e-12,
                    atol=1e-12, dense_output=True)
    assert sol.success
    E = np.array([free.energy(x[:n], x[n:])
                  for x in sol.sol(np.linspace(0, 5, 101)).T])
    scale = abs(E[0]) + 0.5 * x0[n:] @ free.inertia(x0[:n]) @ x0[n:]
    drift = np.abs(E - E[0]).max() / scale
    assert drift < 1e-6, drift       # measured 5e-12 (UR5), 1e-12 (Panda)
    # the measure sees a loss: the same run with viscous friction
    damped = free.replace(friction=nfb.Friction(viscous=0.05))
    sol = solve_ivp(lambda t, x: np.r_[x[n:], damped.forward_dynamics(
        x[:n], x[n:], zero)], (0.0, 5.0), x0, method='DOP853', rtol=1e-10,
        atol=1e-10)
    x = sol.y[:, -1]
    assert (E[0] - damped.energy(x[:n], x[n:])) / scale > 1e-4


def test_robot_jacobians_equal_central_differences(robot, rng):
    arm, _ = robot
    fric = arm.replace(friction=nfb.Friction(0.5, 0.3, 0.5))
    for model in (arm, fric):
        for q, dq, tau, td in _states(rng, arm.n, 5):
            got = model.jacobians(q, dq, tau, td)
            want = nfb.numerical_jacobians(model, q, dq, tau, td)
            for a, b in zip(got, want):
                # measured about 2e-9 relative
                assert np.abs(a - b).max() < 1e-6 * max(1.0,
                                                        np.abs(b).max())


# ---------------------------------------------------------------------------
# the plant block
# ---------------------------------------------------------------------------

def test_plant_runs_the_serial_kernel(pin, erd, rng):
    arm, _ = _robot(pin, erd, 'ur5')
    plant = nfb.arm_plant(arm)
    # the chain's structure is constant, its link data are params
    from nfblocks.blocks.plant import SERIAL_FLOATS
    assert set(plant.params) == set(SERIAL_FLOATS)
    assert set(plant.constants) == set(KERNEL_PARAMS) - set(SERIAL_FLOATS)
    kp = arm.kernel_params()
    for key in SERIAL_FLOATS:
        np.testing.assert_array_equal(plant.params[key], kp[key])
    assert plant._jitted().compiled or not sk.JITTED
    n = arm.n
    for q, dq, tau, td in _states(rng, n, 5):
        dx = plant.dynamics(0.0, np.r_[q, dq], np.r_[tau, td])
        np.testing.assert_array_equal(dx[:n], dq)
        np.testing.assert_allclose(dx[n:], arm.forward_dynamics(q, dq, tau,
                                                                td),
                                   rtol=1e-13, atol=1e-13)
        A, B, C, D = plant.jacobian(0.0, np.r_[q, dq], np.r_[tau, td])
        Jq, Jdq, Jtau = arm.jacobians(q, dq, tau, td)
        np.testing.assert_array_equal(A[n:, :n], Jq)
        np.testing.assert_array_equal(A[n:, n:], Jdq)
        np.testing.assert_array_equal(B[n:, :n], Jtau)
        np.testing.assert_array_equal(B[n:, n:], -Jtau)
    assert plant_model(plant)(3.0) is arm
    with pytest.raises(ValueError, match='schedule.*SerialArm'):
        nfb.arm_plant(arm, schedule=[(1.0, arm.replace(g=1.0))])


def _ur5_loop(arm):
    """The UR5 in the NFN loop of ``examples/three_link_nfn.py``: a
    sinusoid of 0.4 rad about a bent pose, the plant starting on it, and
    five output-partition centres per joint spread over the range of the
    inverse-dynamics torque along the reference (plus a margin)."""
    n = arm.n
    offset = np.array([0.0, -1.2, 1.5, -1.0, 1.4, 0.0])
    amp = 0.4
    phase = np.array([0.0 if i % 2 == 0 else np.pi / 2 for i in range(n)])
    ref = nfb.sinusoid_reference(amplitude=amp, phase=phase, offset=offset)
    ts = np.linspace(0.0, 2 * np.pi, 200)
    taus = np.array([arm.inverse_dynamics(amp * np.sin(t + phase) + offset,
                                          amp * np.cos(t + phase),
                                          -amp * np.sin(t + phase))
                     for t in ts])
    lo, hi = taus.min(axis=0), taus.max(axis=0)
    pad = 0.1 * (hi - lo) + 1.0
    centres = [np.linspace(a - p, b + p, 5).tolist()
               for a, b, p in zip(lo, hi, pad)]
    nfn = nfb.nfn_estimator(centres, Df=1.5, modification=None)
    plant = nfb.arm_plant(arm, q0=amp * np.sin(phase) + offset,
                          dq0=amp * np.cos(phase))
    return nfb.closed_loop(plant, nfn, ref)


def test_ur5_loop_compiled_equals_scheduled(pin, erd):
    pytest.importorskip('CyRK')
    from nfblocks.engine import compiled
    if not compiled.available():
        pytest.skip('the compiled backend needs numba and CyRK')
    arm, _ = _robot(pin, erd, 'ur5')
    loop = _ur5_loop(arm)
    rc = nfb.simulate(loop, 0.5, backend='compiled')
    rs = nfb.simulate(loop, 0.5, backend='scheduled')
    assert (rc.backend, rs.backend) == ('compiled', 'scheduled')
    assert rc.states.shape == rs.states.shape
    diff = np.abs(rc.states - rs.states).max() / np.abs(rs.states).max()
    assert diff < 1e-9, diff             # measured about 4e-15
    # it tracks: the error stays small over the horizon
    e = rs.outputs[[rs.output_labels.index(f'e[{i}]') for i in range(6)]]
    assert np.abs(e).max() < 0.2


def test_pickle_round_trip(pin, erd, rng, tmp_path):
    arm, _ = _robot(pin, erd, 'panda')
    back = pickle.loads(pickle.dumps(arm))
    assert back == arm and hash(back) == hash(arm)
    assert back is not arm and repr(back) == repr(arm)
    q, dq, tau, td = _states(rng, arm.n, 1)[0]
    for name, args in (('forward_dynamics', (q, dq, tau, td)),
                       ('coriolis', (q, dq)), ('inertia', (q,)),
                       ('jacobians', (q, dq, tau, td))):
        np.testing.assert_array_equal(getattr(back, name)(*args),
                                      getattr(arm, name)(*args))
    assert back.replace(g=1.0) != arm
    plant = nfb.arm_plant(arm, q0=q)
    pb = pickle.loads(pickle.dumps(plant))
    x, u = np.r_[q, dq], np.r_[tau, td]
    np.testing.assert_array_equal(pb.dynamics(0.0, x, u), plant.dynamics(0.0, x, u))
    for a, b in zip(pb.jacobian(0.0, x, u), plant.jacobian(0.0, x, u)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(pb.x0, plant.x0)
    assert plant_model(pb)(0.0) == arm


def test_constructor_checks_the_link_data():
    good = dict(parents=[-1, 0], joint_types=[0, 1],
                axes=[[0, 0, 1], [1, 0, 0]], rotations=[np.eye(3)] * 2,
                translations=np.zeros((2, 3)), masses=[1.0, 2.0],
                coms=np.zeros((2, 3)), inertias=[np.eye(3)] * 2)
    arm = nfb.SerialArm(**good)
    assert arm.joint_kinds == ('revolute', 'prismatic')
    for key, value, match in (('parents', [0, 0], 'parents'),
                              ('joint_types', [0, 2], 'joint_types'),
                              ('axes', [[0, 0, 2], [1, 0, 0]], 'unit'),
                              ('masses', [1.0, -1.0], 'masses'),
                              ('rotations', [np.eye(3), -np.eye(3)],
                               'rotation')):
        with pytest.raises(ValueError, match=match):
            nfb.SerialArm(**dict(good, **{key: value}))
    with pytest.raises(AttributeError, match='immutable'):
        arm.n = 3


def test_imports_and_runs_without_pinocchio():
    """nfblocks imports with Pinocchio blocked; a SerialArm from link data
    (or unpickled) computes its dynamics, and what needs Pinocchio says
    so."""
    code = textwrap.dedent('''
        import sys
        sys.modules['pinocchio'] = None
        import numpy as np, nfblocks as nfb
        arm = nfb.SerialArm(parents=[-1], joint_types=[0], axes=[[0, 0, 1]],
                            rotations=[np.eye(3)], translations=[[0, 0, 0]],
                            masses=[2.0], coms=[[0.5, 0, 0]],
                            inertias=[np.zeros((3, 3))], g=[0, -9.8, 0])
        print(float(arm.forward_dynamics([0.0], [0.0], [0.0])[0]))
        try:
            arm.coriolis([0.0], [0.0])
        except ImportError as exc:
            print('ImportError', 'pip install pin' in str(exc))
        try:
            nfb.SerialArm.from_urdf('<robot name="x"/>')
        except ImportError as exc:
            print('ImportError', 'pip install pin' in str(exc))
    ''')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True,
                         text=True, check=True).stdout.split('\n')
    assert float(out[0]) == pytest.approx(-19.6)      # -m g l / (m l^2)
    assert out[1:3] == ['ImportError True', 'ImportError True']


def test_model_derivatives_equal_central_differences(robot, rng):
    """``inertia_derivative`` and ``bias_jacobians`` (Pinocchio's RNEA
    derivatives, friction included) against central differences of the
    numba kernels' ``inertia`` and ``bias``."""
    arm = robot[0].replace(friction=nfb.Friction(viscous=0.3, coulomb=0.2))
    n, h = arm.n, 1e-6
    q, dq = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    E = np.eye(n)
    num = np.stack([(arm.inertia(q + h * E[k]) - arm.inertia(q - h * E[k]))
                    / (2 * h) for k in range(n)])
    np.testing.assert_allclose(arm.inertia_derivative(q), num, atol=1e-7)
    dNq, dNv = arm.bias_jacobians(q, dq)
    nq = np.stack([(arm.bias(q + h * E[k], dq) - arm.bias(q - h * E[k], dq))
                   / (2 * h) for k in range(n)], axis=1)
    nv = np.stack([(arm.bias(q, dq + h * E[k]) - arm.bias(q, dq - h * E[k]))
                   / (2 * h) for k in range(n)], axis=1)
    scale = max(np.abs(nq).max(), 1.0)
    np.testing.assert_allclose(dNq, nq, atol=1e-7 * scale)
    np.testing.assert_allclose(dNv, nv, atol=1e-7 * scale)


def test_ur5_ctpd_loop_linearizes_analytically(pin, erd):
    """``linearize_along`` on the UR5 CT-PD loop uses the blocks' analytic
    Jacobians (plant: ABA derivatives; CT-PD: RNEA derivatives) and agrees
    with central differences of the whole loop to 1e-6 (relative to the
    largest entry)."""
    arm = _robot(pin, erd, 'ur5')[0]
    n = arm.n
    offset = np.array([0.0, -1.2, 1.5, -1.0, 1.4, 0.0])
    ref = nfb.sinusoid_reference(amplitude=0.4, offset=offset)
    masses = arm.kernel_params()['masses'] * np.r_[np.ones(n - 1), 1.2]
    true = arm.replace(masses=masses)
    loop = nfb.closed_loop(nfb.arm_plant(true, q0=offset),
                           nfb.ctpd_controller(arm), ref)
    resp = nfb.simulate(loop, 0.5, dt=0.05)
    times = resp.time[[1, 5, 10]]
    lin = nfb.linearize_along(loop, resp, times=times)
    assert lin.method == 'analytic'
    num = nfb.linearize_along(loop, resp, times=times, method='numerical')
    for a, b in ((lin.A, num.A), (lin.B, num.B)):
        assert np.abs(a - b).max() <= 1e-6 * max(np.abs(b).max(), 1.0)


def test_ctpd_on_a_serial_arm_runs_compiled_and_is_its_inverse_dynamics(
        pin, erd):
    """CT-PD on a SerialArm is a compiled kernel (the chain's inverse
    dynamics at the commanded acceleration): its output equals the model's
    ``inverse_dynamics`` at ``ddqd + Kv de + Kp e``, and the UR5 CT-PD loop
    runs on the compiled backend with the scheduled backend's states."""
    arm = _robot(pin, erd, 'ur5')[0]
    n = arm.n
    ctpd = nfb.ctpd_controller(arm, Kp=150.0, Kv=25.0)
    rng = np.random.default_rng(7)
    u = rng.uniform(-1, 1, 5 * n)
    q, dq, qd, dqd, ddqd = u.reshape(5, n)
    a = ddqd + 25.0 * (dqd - dq) + 150.0 * (qd - q)
    np.testing.assert_allclose(ctpd.output(0.0, [], u),
                               arm.inverse_dynamics(q, dq, a),
                               rtol=1e-10, atol=1e-10)
    from nfblocks.blocks.ctpd import ctpd_model
    assert ctpd_model(ctpd) is arm
    offset = np.array([0.0, -1.2, 1.5, -1.0, 1.4, 0.0])
    loop = nfb.closed_loop(nfb.arm_plant(arm, q0=offset), ctpd,
                           nfb.sinusoid_reference(amplitude=0.4,
                                                  offset=offset))
    fast = nfb.simulate(loop, 0.5, dt=0.05)
    slow = nfb.simulate(loop, 0.5, dt=0.05, backend='scheduled')
    assert fast.backend == 'compiled'
    scale = max(np.abs(slow.states).max(), 1.0)
    assert np.abs(fast.states - slow.states).max() <= 1e-9 * scale


def test_serial_link_data_are_run_time_params(pin, erd):
    """A payload sweep on a SerialArm plant needs no new plant: its masses,
    centres of mass and inertias are params, and a run with a heavier last
    link equals a run of a plant rebuilt around ``arm.replace(...)``, on
    the compiled backend without compiling again; the plant's Jacobian
    and CT-PD's nominal model follow the params."""
    from nfblocks.engine import kernelcode as kc
    from nfblocks.blocks.plant import plant_model
    from nfblocks.blocks.ctpd import ctpd_model
    arm = _robot(pin, erd, 'ur5')[0]
    n = arm.n
    kp = arm.kernel_params()
    masses = kp['masses'] * np.r_[np.ones(n - 1), 1.5]
    inertias = kp['inertias'].copy()
    inertias[-1] *= 1.5
    payload = {'masses': masses, 'inertias': inertias}
    heavy = arm.replace(masses=masses, inertias=inertias)
    offset = np.array([0.0, -1.2, 1.5, -1.0, 1.4, 0.0])
    ref = nfb.sinusoid_reference(amplitude=0.4, offset=offset)

    def loop(true):
        return nfb.closed_loop(nfb.arm_plant(true, q0=offset),
                               nfb.ctpd_controller(arm), ref)

    base = loop(arm)
    nfb.simulate(base, 0.3, dt=0.05)
    count = kc.COMPILED
    swept = nfb.simulate(base, 0.3, dt=0.05, params=payload)
    assert kc.COMPILED == count and swept.backend == 'compiled'
    rebuilt = nfb.simulate(loop(heavy), 0.3, dt=0.05)
    scale = max(np.abs(rebuilt.states).max(), 1.0)
    assert np.abs(swept.states - rebuilt.states).max() <= 1e-9 * scale
    assert not np.allclose(swept.states, nfb.simulate(base, 0.3,
                                                      dt=0.05).states)
    plant = [s for s in base.syslist if s.name == 'plant'][0]
    assert plant_model(plant, payload)(0.0) == heavy
    rng = np.random.default_rng(2)
    x, u = rng.uniform(-1, 1, 2 * n), rng.uniform(-5, 5, 2 * n)
    A = plant.jacobian(0.1, x, u, params=payload)[0]
    A_heavy = nfb.arm_plant(heavy).jacobian(0.1, x, u)[0]
    np.testing.assert_allclose(A, A_heavy, rtol=1e-10, atol=1e-10)
    ctpd = [s for s in base.syslist if s.name == 'ctpd'][0]
    hat = {'masses_hat': masses, 'inertias_hat': inertias}
    assert ctpd_model(ctpd, hat) == heavy
    uu = rng.uniform(-1, 1, 5 * n)
    np.testing.assert_allclose(
        ctpd.output(0.0, [], uu, params=hat),
        nfb.ctpd_controller(heavy).output(0.0, [], uu), rtol=1e-10,
        atol=1e-10)
    with pytest.raises(ValueError, match="'inertias'.*symmetric"):
        nfb.simulate(base, 0.1, params={'inertias': inertias + np.triu(
            np.ones((3, 3)), 1)})
    with pytest.raises(ValueError, match="'g' must have shape"):
        nfb.simulate(base, 0.1, params={'g': 9.81})
