"""The checks of a URDF that :meth:`SerialArm.from_urdf
<nfblocks.SerialArm.from_urdf>` makes before Pinocchio parses it.

:func:`_read_urdf` reads a URDF source (a file, or the XML text), parses the
XML and checks the joints and links of its ``<robot>`` that the arm's
dynamics use (:func:`_check_urdf`): joint types, ``<mimic>`` joints, joint
axes, and the masses and rotational inertias of the links that move with a
joint, each fault named with its joint or link.  :func:`_psd_tensor` (the
positive-semidefinite check of an inertia) also serves the checks of a
Pinocchio model's bodies (:mod:`nfblocks.models._pinocchio_model`).
Nothing here needs Pinocchio.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np

from .._checks import real, vector

# -- checks of a URDF's joints and links -------------------------------------
#: Joint types of URDF that Pinocchio's parser knows, with their degrees of
#: freedom; SerialArm takes the 1-DoF ones but ``continuous`` (refused in
#: :meth:`SerialArm.from_pinocchio`, where it is a 2-coordinate joint).
_URDF_DOF = {'revolute': 1, 'continuous': 1, 'prismatic': 1, 'fixed': 0,
             'floating': 6, 'planar': 3}
_INERTIA_KEYS = ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')


def _urdf_numbers(what, text, count):
    """The numbers of a URDF attribute (``'0 0 1'``), checked as ``count``
    finite numbers; ``what`` names it in the message."""
    if text is None:
        raise ValueError(f"{what} is missing")
    try:
        values = [float(s) for s in text.split()]
    except ValueError:
        values = None
    if values is None or len(values) != count:
        raise ValueError(f"{what} must be {count} number"
                         f"{'s' if count > 1 else ''}, got {text!r}")
    if count == 1:
        return real(what, values[0])
    return vector(what, values, count)


def _psd_tensor(what, tensor, detail):
    """Refuse a rotational inertia ``tensor`` that is not positive
    semidefinite (round-off of 1e-9 relative, 1e-12 kg m^2 absolute
    allowed); ``detail`` is the value for the message."""
    eig = np.linalg.eigvalsh(tensor)
    if eig[0] < -(1e-9 * np.abs(eig).max() + 1e-12):
        raise ValueError(
            f"{what} must be a positive semidefinite tensor (kg m^2), got "
            f"{detail} (eigenvalues {[float(f'{e:.6g}') for e in eig]})")


def _check_urdf(root, lock):
    """Check the joints and links of a parsed URDF (``root``, its
    ``<robot>`` element) that the arm's dynamics use; ``lock`` as for
    :meth:`SerialArm.from_urdf` (locked joints count as fixed).

    Raises ValueError, naming the joint or link and the value, for a joint
    type other than 1-DoF revolute or prismatic (continuous ones are left
    to :meth:`SerialArm.from_pinocchio`), a ``<mimic>`` joint, an axis that
    is not 3 finite numbers or is zero, and, on a link that moves with a
    joint, a mass that is not a finite number >= 0 or a rotational inertia
    that is not finite and positive semidefinite.
    """
    if isinstance(lock, str):
        locked = {lock}
    elif isinstance(lock, dict):
        locked = set(lock)
    else:
        try:
            locked = {s for s in (lock or ()) if isinstance(s, str)}
        except TypeError:
            locked = set()
    up = {}                                  # child link: (parent, moves)
    for joint in root.findall('joint'):
        name = joint.get('name')
        kind = joint.get('type')
        moves = kind != 'fixed' and name not in locked
        parent, child = joint.find('parent'), joint.find('child')
        if parent is not None and child is not None:
            up[child.get('link')] = (parent.get('link'), moves)
        if kind not in _URDF_DOF:
            raise ValueError(
                f"joint {name!r} has type {kind!r}, which URDF (and "
                f"Pinocchio's parser) does not know; SerialArm takes only "
                f"1-DoF revolute and prismatic joints (and fixed ones, "
                f"merged into their parent link)")
        if kind == 'fixed':
            continue
        axis = joint.find('axis')
        if axis is not None and kind != 'floating':
            what = f"joint {name!r}: axis xyz"
            v = _urdf_numbers(what, axis.get('xyz'), 3)
            if not np.linalg.norm(v) > 0:
                raise ValueError(f"{what} must be a non-zero vector, got "
                                 f"{axis.get('xyz')!r}")
        if not moves:
            continue
        if _URDF_DOF[kind] != 1:
            raise ValueError(
                f"joint {name!r} is a {kind} joint ({_URDF_DOF[kind]} "
                f"degrees of freedom); SerialArm takes only 1-DoF revolute "
                f"and prismatic joints (lock it, or make it fixed)")
        mimic = joint.find('mimic')
        if mimic is not None:
            attrs = ' '.join(f'{k}="{mimic.get(k)}"' for k in
                             ('joint', 'multiplier', 'offset')
                             if mimic.get(k) is not None)
            raise ValueError(
                f"joint {name!r} mimics joint {mimic.get('joint')!r} "
                f"(<mimic {attrs}/>); SerialArm has no coupled joints: lock "
                f"joint {name!r} (lock=[{name!r}, ...]) or remove its "
                f"<mimic> element to make it an independent joint")

    def moving(link):
        seen = set()
        while link in up and link not in seen:
            seen.add(link)
            link, moves = up[link]
            if moves:
                return True
        return False

    for link in root.findall('link'):
        lname = link.get('name')
        inertial = link.find('inertial')
        if inertial is None or not moving(lname):
            continue
        what = f"link {lname!r}"
        mass = inertial.find('mass')
        if mass is None:
            raise ValueError(f"{what}: <inertial> has no <mass>")
        real(f"{what}: mass", _urdf_numbers(f"{what}: mass",
                                            mass.get('value'), 1),
             nonnegative=True)
        inertia = inertial.find('inertia')
        if inertia is None:
            raise ValueError(f"{what}: <inertial> has no <inertia>")
        text = ' '.join(f'{k}="{inertia.get(k)}"' for k in _INERTIA_KEYS)
        values = []
        for key in _INERTIA_KEYS:
            values.append(_urdf_numbers(f"{what}: inertia {key}",
                                        inertia.get(key), 1))
        xx, xy, xz, yy, yz, zz = values
        _psd_tensor(f"{what}: inertia",
                    np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]),
                    text)


def _read_urdf(source, lock):
    """``(path, text)`` of a URDF ``source`` (a path to a ``.urdf`` file, or
    the URDF XML itself: ``path`` is then None), its XML parsed and, for a
    ``<robot>``, its joints and links checked (:func:`_check_urdf`; ``lock``
    as for :meth:`SerialArm.from_urdf`).

    Raises FileNotFoundError (neither URDF text nor an existing file),
    TypeError (not a path or text) or ValueError (not valid XML, or a
    fault :func:`_check_urdf` finds, prefixed with where the URDF is from).
    """
    if isinstance(source, bytes):
        source = source.decode()
    if isinstance(source, str) and '<robot' in source:
        path, text, where = None, source, 'the URDF text'
    elif isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"no URDF file {path!r}")
        with open(path, 'rb') as f:
            text, where = f.read(), f"URDF file {path!r}"
    else:
        raise TypeError(f"source must be a URDF path or URDF text, got "
                        f"{type(source).__name__}")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"{where} is not valid XML ({exc})") from None
    if root.tag == 'robot':
        try:
            _check_urdf(root, lock)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    return path, text
