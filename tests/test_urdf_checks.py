"""SerialArm.from_urdf and from_pinocchio refuse arms they cannot simulate.

Each fault of a small two-link URDF written here (a negative or
non-positive-semidefinite inertia, a link without ``<inertial>``, a
``mass="nan"``, a ``<mimic>`` joint, a spherical, floating or planar joint,
a zero axis) is a ValueError naming the joint or link and the value; links
fixed to the base and locked joints are not part of the arm and are not
checked.  Needs Pinocchio (skipped without it).
"""

import re

import numpy as np
import pytest

import nfblocks as nfb

pin = pytest.importorskip('pinocchio')

ZERO = 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"'
SMALL = 'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"'


def link(name, mass='1.0', inertia=SMALL, x=0.5, inertial=True):
    body = (f'<inertial><origin xyz="{x} 0 0"/><mass value="{mass}"/>'
            f'<inertia {inertia}/></inertial>') if inertial else ''
    return f'<link name="{name}">{body}</link>'


def joint(name, parent, child, kind='revolute', x=0.0, axis='0 0 1',
          extra=''):
    limit = '<limit lower="-3" upper="3" effort="40" velocity="6"/>' \
        if kind in ('revolute', 'prismatic') else ''
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{x} 0 0"/>'
            f'<axis xyz="{axis}"/>{limit}{extra}</joint>')


def urdf(link1=None, link2=None, elbow=None, more=''):
    """The two-link arm ``base -shoulder- link1 -elbow- link2``, with the
    pieces given replaced."""
    return ('<?xml version="1.0"?><robot name="two_link"><link name="base"/>'
            + joint('shoulder', 'base', 'link1')
            + (link1 or link('link1'))
            + (elbow or joint('elbow', 'link1', 'link2', x=1.0))
            + (link2 or link('link2', '0.7'))
            + more + '</robot>')


def refused(source, phrase, **kw):
    with pytest.raises(ValueError) as info:
        nfb.SerialArm.from_urdf(source, **kw)
    message = str(info.value)
    assert re.search(phrase, message), message
    return message


def test_the_good_arm_loads():
    arm = nfb.SerialArm.from_urdf(urdf())
    assert arm.n == 2 and arm.joint_names == ('shoulder', 'elbow')
    assert np.linalg.eigvalsh(arm.inertia([0.0, 0.0])).min() > 0


def test_negative_inertia_is_refused():
    bad = SMALL.replace('iyy="0.01"', 'iyy="-5"')
    refused(urdf(link1=link('link1', inertia=bad)),
            r"^the URDF text: link 'link1': inertia must be a positive "
            r"semidefinite tensor \(kg m\^2\), got ixx=\"0.01\" ixy=\"0\" "
            r"ixz=\"0\" iyy=\"-5\" iyz=\"0\" izz=\"0.01\" \(eigenvalues "
            r"\[-5.0, ")


def test_inertia_with_positive_diagonal_but_not_psd_is_refused():
    bad = 'ixx="1" ixy="5" ixz="0" iyy="1" iyz="0" izz="1"'
    refused(urdf(link2=link('link2', inertia=bad)),
            r"link 'link2': inertia must be a positive semidefinite tensor "
            r".*ixy=\"5\".*eigenvalues \[-4.0, 1.0, 6.0\]")


def test_nan_inertia_entry_is_refused():
    bad = SMALL.replace('ixx="0.01"', 'ixx="nan"')
    refused(urdf(link1=link('link1', inertia=bad)),
            r"link 'link1': inertia ixx must be finite, got nan")


@pytest.mark.parametrize('mass, phrase', [
    ('nan', r"link 'link2': mass must be finite, got nan"),
    ('inf', r"link 'link2': mass must be finite, got inf"),
    ('-1', r"link 'link2': mass must be >= 0, got -1.0"),
    ('heavy', r"link 'link2': mass must be 1 number, got 'heavy'"),
])
def test_mass_that_is_not_a_finite_number_is_refused(mass, phrase):
    refused(urdf(link2=link('link2', mass)), phrase)


def test_link_without_inertial_makes_a_singular_arm():
    message = refused(
        urdf(link2=link('link2', inertial=False)),
        r"joint 'elbow' of model 'two_link' moves nothing with inertia "
        r"about its axis: the inertia matrix M\(q\) is singular at q = 0")
    assert "links ['link2'], has mass 0 kg (a URDF link without " \
        "<inertial> has no mass)" in message


def test_zero_mass_link_makes_a_singular_arm():
    refused(urdf(link2=link('link2', '0', ZERO)),
            r"joint 'elbow' .*singular at q = 0 .*links \['link2'\], has "
            r"mass 0 kg")


def test_point_masses_on_the_joint_axis_make_a_singular_arm():
    """Both bodies on the shoulder's x axis, without rotational inertia:
    the shoulder moves nothing (a mass is no help there)."""
    source = urdf(link1=link('link1', '1.3', ZERO),
                  link2=link('link2', '0.7', ZERO)).replace(
        '<axis xyz="0 0 1"/>', '<axis xyz="1 0 0"/>', 1)
    message = refused(source, r"joint 'shoulder' .*singular at q = 0 "
                              r".*links \['link1'\], has mass 1.3 kg;")
    assert 'without <inertial>' not in message


def test_mimic_joint_is_refused_unless_locked():
    mimic = joint('elbow', 'link1', 'link2', x=1.0,
                  extra='<mimic joint="shoulder" multiplier="2" '
                        'offset="0.1"/>')
    refused(urdf(elbow=mimic),
            r"joint 'elbow' mimics joint 'shoulder' \(<mimic "
            r"joint=\"shoulder\" multiplier=\"2\" offset=\"0.1\"/>\); "
            r"SerialArm has no coupled joints: lock joint 'elbow'")
    arm = nfb.SerialArm.from_urdf(urdf(elbow=mimic), lock=['elbow'])
    assert arm.joint_names == ('shoulder',)


def test_spherical_joint_is_refused_naming_it():
    message = refused(
        urdf(elbow=joint('elbow', 'link1', 'link2', 'spherical', x=1.0)),
        r"joint 'elbow' has type 'spherical', which URDF \(and Pinocchio's "
        r"parser\) does not know; SerialArm takes only 1-DoF revolute and "
        r"prismatic joints")
    assert 'valid URDF model' not in message


@pytest.mark.parametrize('kind, dof', [('floating', 6), ('planar', 3)])
def test_multi_dof_joint_is_refused_naming_it(kind, dof):
    refused(urdf(elbow=joint('elbow', 'link1', 'link2', kind, x=1.0)),
            rf"joint 'elbow' is a {kind} joint \({dof} degrees of freedom\); "
            rf"SerialArm takes only 1-DoF revolute and prismatic joints")


@pytest.mark.parametrize('axis, phrase', [
    ('0 0 0', r"joint 'elbow': axis xyz must be a non-zero vector, got "
              r"'0 0 0'"),
    ('0 nan 1', r"joint 'elbow': axis xyz must be finite, got "
                r"\[0.0, nan, 1.0\]"),
    ('1', r"joint 'elbow': axis xyz must be 3 numbers, got '1'"),
])
def test_bad_axis_is_refused_naming_the_joint(axis, phrase):
    refused(urdf(elbow=joint('elbow', 'link1', 'link2', x=1.0, axis=axis)),
            phrase)


def test_links_fixed_to_the_base_are_not_checked():
    """A sensor fixed to the base is no part of the arm's dynamics: its
    inertia is not checked; a massless tool frame fixed to the last link
    (UR5's ``tool0``) is fine."""
    bad = SMALL.replace('iyy="0.01"', 'iyy="-5"')
    more = (joint('mount', 'base', 'sensor', 'fixed')
            + link('sensor', inertia=bad)
            + joint('tool', 'link2', 'tool0', 'fixed', x=0.6)
            + link('tool0', '0', ZERO))
    arm = nfb.SerialArm.from_urdf(urdf(more=more))
    assert arm.n == 2
    # fixed to the moving link2, the same inertia is refused
    more = joint('grip', 'link2', 'sensor', 'fixed') + link('sensor',
                                                            inertia=bad)
    refused(urdf(more=more), r"link 'sensor': inertia must be a positive "
                             r"semidefinite tensor")


def test_file_source_is_named(tmp_path):
    path = tmp_path / 'arm.urdf'
    path.write_text(urdf(link2=link('link2', 'nan')))
    refused(path, rf"^URDF file {re.escape(repr(str(path)))}: link 'link2': "
                  rf"mass must be finite, got nan")
    path.write_text('<robot name="x"><link name="a">')
    refused(path, rf"^URDF file {re.escape(repr(str(path)))} is not valid "
                  rf"XML")


def test_from_pinocchio_refuses_a_bad_body_naming_the_joint():
    model = pin.buildModelFromXML(urdf())
    body = model.inertias[2]
    body.inertia = np.diag([0.01, -5.0, 0.01])   # pin.Inertia() refuses it
    model.inertias[2] = body
    with pytest.raises(ValueError, match=r"joint 'elbow' of model 'two_link'"
                                         r": body inertia must be a positive "
                                         r"semidefinite tensor"):
        nfb.SerialArm.from_pinocchio(model)
    model.inertias[2] = pin.Inertia(-1.0, np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match=r"joint 'elbow' of model 'two_link'"
                                         r": body mass must be >= 0, got "
                                         r"-1.0"):
        nfb.SerialArm.from_pinocchio(model)
    body.mass = float('nan')
    model.inertias[2] = body
    with pytest.raises(ValueError, match=r"joint 'elbow' of model 'two_link'"
                                         r": body mass must be finite, got "
                                         r"nan"):
        nfb.SerialArm.from_pinocchio(model)
    model.inertias[2] = pin.Inertia(0.0, np.zeros(3), np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"joint 'elbow' of model 'two_link'"
                                         r" moves nothing with inertia about "
                                         r"its axis"):
        nfb.SerialArm.from_pinocchio(model)
