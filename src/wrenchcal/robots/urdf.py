"""A serial chain from a URDF file: a documented subset, read with the standard library.

The reader takes the kinematic chain from ``base_link`` to ``sensor_link`` (the link
whose frame the force-torque sensor measures in) and turns it into a
:class:`~wrenchcal.robots.chain.Chain`.

**Subset read.** Only direct children ``<link name>`` and ``<joint name type>`` of
the ``<robot>`` element, and in a joint ``<parent link>``, ``<child link>``,
``<origin xyz rpy>``, ``<axis xyz>``, ``<limit lower upper>`` and ``<mimic>``.
Everything else — visuals and collisions (their meshes need not exist; ``package://``
URIs are never opened), inertials, ``<transmission>``, ``<gazebo>``,
``<ros2_control>``, ``<xacro:…>`` elements, comments (xacro leftovers in them
included), processing instructions — is ignored.

**Conventions (URDF).** A joint's frame is its parent link's frame moved by the
origin, ``T = Trans(xyz) R(rpy)`` with the fixed-axis roll-pitch-yaw
``R = Rz(yaw) Ry(pitch) Rx(roll)``; the joint then rotates about, or slides along,
its ``axis`` (default ``(1, 0, 0)``, normalised; a zero axis is refused) in that
frame, and the child link's frame is the result. Missing ``xyz`` / ``rpy`` are zero.

**Chain.** Every actuated joint on the chain, in order from ``base_link`` to
``sensor_link``, becomes

1. a :class:`FixedTransform` (its origin);
2. six error motions, zero at nominal, each with its own parameter: translations
   along x, y, z (``<joint>_dx``, ``_dy``, ``_dz``, kind ``"length"``), then
   rotations about x, y, z (``<joint>_rx``, ``_ry``, ``_rz``, kind ``"angle"``), all
   in the joint frame, group ``"joint <joint>"``;
3. the joint's own :class:`Motion` along its axis, ``joint=`` its index.

A ``fixed`` joint on the chain is its origin only.

**Joint types and limits.** ``revolute`` (rad) and ``prismatic`` (m) joints take
``lower`` / ``upper`` from ``<limit>``. URDF requires ``<limit>`` on these two
types, so a missing ``<limit>`` element is an error; a missing ``lower`` or
``upper`` attribute is 0, as the URDF specification (and urdfdom) say; non-finite
limits or ``lower > upper`` are errors. ``continuous`` joints turn by any angle:
their limits are ``-inf, inf`` whatever ``<limit>`` says. ``mimic``, ``floating``,
``planar`` (or unknown) joints on the chain are refused; off the chain (a
gripper's fingers, another arm) they are allowed.

**Checks.** The whole file's structure is checked — unique link and joint names,
every joint with a parent and a child that are declared links, no link the child
of two joints, no cycle — but numbers (origins, axes, limits) only on the chain's
joints: a NaN, an inf or a malformed number there is an error naming the joint and
the attribute. Every error is a one-line :class:`~wrenchcal.io.InputError` that
starts with ``name_for_errors``.

**Hostile files.** Files over :data:`MAX_URDF_BYTES` are refused unread, and so is
any document type declaration (``<!DOCTYPE …>``, hence every ``<!ENTITY …>``): no
entity is ever expanded, so an entity bomb costs nothing. No URI in the file is
ever opened.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Literal
from xml.parsers import expat

import numpy as np
from numpy.typing import NDArray

from wrenchcal.io import InputError, read_bytes
from wrenchcal.params import Parameter
from wrenchcal.robots.chain import Chain, ChainJoint, FixedTransform, Motion, Step

Array = NDArray[np.float64]

#: Largest URDF file read, bytes (real arms' URDFs are well under 1 MB).
MAX_URDF_BYTES = 50 * 1024 * 1024

#: Joint types of the URDF specification.
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")

_ERROR_AXES: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("x", (1.0, 0.0, 0.0)),
    ("y", (0.0, 1.0, 0.0)),
    ("z", (0.0, 0.0, 1.0)),
)


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF, as read (numbers parsed later, and only on the chain).

    Attributes
    ----------
    name : str
    type : str
        The ``type`` attribute, e.g. ``"revolute"``.
    parent, child : str
        Link names.
    element : xml.etree.ElementTree.Element
        The ``<joint>`` element.
    """

    name: str
    type: str
    parent: str
    child: str
    element: ET.Element


class _Refused(Exception):
    """Raised inside the expat handlers to stop parsing a file we will not read."""


def parse_xml(data: bytes, name_for_errors: str) -> ET.Element:
    """Parse ``data`` into an element tree, refusing any document type declaration.

    A plain :mod:`xml.parsers.expat` parser feeds :class:`xml.etree.ElementTree.TreeBuilder`;
    a ``<!DOCTYPE`` (the only place an ``<!ENTITY`` can stand) stops it at once, so no
    entity is declared or expanded. Comments and processing instructions are dropped.

    Raises
    ------
    InputError
        Not well-formed XML (with the line), or a DOCTYPE / ENTITY declaration.
    """
    builder = ET.TreeBuilder()
    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)

    def refuse_doctype(*_args: object) -> None:
        raise _Refused("a DOCTYPE declaration (entities are not read)")

    def refuse_entity(*_args: object) -> None:
        raise _Refused("an ENTITY declaration (entities are not read)")

    def start(tag: str, attrs: dict[str, str]) -> None:
        builder.start(tag, attrs)

    def end(tag: str) -> None:
        builder.end(tag)

    parser.StartDoctypeDeclHandler = refuse_doctype
    parser.EntityDeclHandler = refuse_entity
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = builder.data
    try:
        parser.Parse(data, True)
    except _Refused as exc:
        raise InputError(f"{name_for_errors}: refused: the file has {exc}, line {parser.CurrentLineNumber}") from None
    except expat.ExpatError as exc:
        raise InputError(f"{name_for_errors}: not a URDF: not well-formed XML ({expat.ErrorString(exc.code)}, line {exc.lineno})") from None
    return builder.close()


def read_urdf_bytes(source: str | os.PathLike[str], name_for_errors: str) -> bytes:
    """The bytes of a URDF file, refusing anything but a regular file of at most :data:`MAX_URDF_BYTES`."""
    return read_bytes(source, MAX_URDF_BYTES, name=name_for_errors)


def _attr(element: ET.Element, key: str, where: str) -> str:
    value = element.get(key)
    if value is None or not value.strip():
        raise InputError(f"{where} has no '{key}' attribute")
    return value.strip()


def _child_link(joint: ET.Element, tag: str, where: str) -> str:
    found = joint.find(tag)
    if found is None:
        raise InputError(f"{where} has no <{tag}>")
    return _attr(found, "link", f"{where} <{tag}>")


def _numbers(text: str | None, count: int, default: tuple[float, ...], where: str) -> tuple[float, ...]:
    """``count`` finite floats from a space-separated attribute, or ``default`` if absent."""
    if text is None:
        return default
    parts = text.split()
    try:
        values = tuple(float(v) for v in parts)
    except ValueError:
        raise InputError(f"{where} = {text.strip()!r} is not {count} numbers") from None
    if len(values) != count:
        raise InputError(f"{where} = {text.strip()!r} is not {count} numbers")
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{where} = {text.strip()!r} is not finite")
    return values


def _number(text: str | None, default: float, where: str) -> float:
    return _numbers(text, 1, (default,), where)[0]


def rpy_matrix(roll: float, pitch: float, yaw: float) -> Array:
    """URDF's fixed-axis roll-pitch-yaw rotation ``Rz(yaw) Ry(pitch) Rx(roll)``, shape (3, 3)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def _origin(joint: ET.Element, where: str) -> FixedTransform:
    origin = joint.find("origin")
    if origin is None:
        return FixedTransform(np.eye(3), np.zeros(3))
    xyz = _numbers(origin.get("xyz"), 3, (0.0, 0.0, 0.0), f"{where} <origin xyz>")
    rpy = _numbers(origin.get("rpy"), 3, (0.0, 0.0, 0.0), f"{where} <origin rpy>")
    return FixedTransform(rpy_matrix(*rpy), np.array(xyz, dtype=float))


def _axis(joint: ET.Element, where: str) -> tuple[float, float, float]:
    axis = joint.find("axis")
    values = _numbers(axis.get("xyz") if axis is not None else None, 3, (1.0, 0.0, 0.0), f"{where} <axis xyz>")
    vector = np.array(values, dtype=float)
    norm = float(np.linalg.norm(vector))
    if not norm > 1e-12:
        raise InputError(f"{where} <axis xyz> = {axis.get('xyz') if axis is not None else ''!r} is a zero vector")
    unit = vector / norm
    return (float(unit[0]), float(unit[1]), float(unit[2]))


def _limits(joint: ET.Element, kind: str, where: str) -> tuple[float, float]:
    if kind == "continuous":
        return -math.inf, math.inf
    limit = joint.find("limit")
    if limit is None:
        raise InputError(f"{where} is {kind} but has no <limit> (URDF requires lower and upper there)")
    lower = _number(limit.get("lower"), 0.0, f"{where} <limit lower>")
    upper = _number(limit.get("upper"), 0.0, f"{where} <limit upper>")
    if lower > upper:
        raise InputError(f"{where} <limit>: lower {lower} is above upper {upper}")
    return lower, upper


def read_structure(root: ET.Element, name_for_errors: str) -> tuple[list[str], dict[str, UrdfJoint]]:
    """Links and joints of a parsed URDF, with the tree checked.

    Returns
    -------
    links : list of str
        Link names, in file order.
    parent_joint : dict
        For every link that is some joint's child, that joint.

    Raises
    ------
    InputError
        Root not ``<robot>``, nameless or duplicate links or joints, a joint without a
        parent or child (or naming an undeclared link), a link that is the child of two
        joints, a cycle.
    """
    file = name_for_errors
    if root.tag != "robot":
        raise InputError(f"{file}: not a URDF: the root element is <{root.tag}>, not <robot>")
    links: list[str] = []
    seen_links: set[str] = set()
    for element in root.findall("link"):
        name = _attr(element, "name", f"{file}: a <link>")
        if name in seen_links:
            raise InputError(f"{file}: link '{name}' is declared twice")
        seen_links.add(name)
        links.append(name)
    parent_joint: dict[str, UrdfJoint] = {}
    seen_joints: set[str] = set()
    for element in root.findall("joint"):
        name = _attr(element, "name", f"{file}: a <joint>")
        where = f"{file}: joint '{name}'"
        if name in seen_joints:
            raise InputError(f"{file}: joint '{name}' is declared twice")
        seen_joints.add(name)
        joint = UrdfJoint(name, _attr(element, "type", where), _child_link(element, "parent", where), _child_link(element, "child", where), element)
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in seen_links:
                raise InputError(f"{where}: {role} link '{link}' is not a <link> of the file")
        if joint.child in parent_joint:
            raise InputError(f"{where}: link '{joint.child}' is already the child of joint '{parent_joint[joint.child].name}'")
        parent_joint[joint.child] = joint
    # every link must reach a root by its parents; otherwise it lies on a cycle
    reaches_root: set[str] = set()
    for start in links:
        path: list[str] = []
        on_path: set[str] = set()
        link = start
        while link in parent_joint and link not in reaches_root:
            if link in on_path:
                raise InputError(f"{file}: joint '{parent_joint[link].name}' closes a cycle of links through '{link}'")
            on_path.add(link)
            path.append(link)
            link = parent_joint[link].parent
        reaches_root.update(path)
        reaches_root.add(link)
    return links, parent_joint


def chain_from_urdf(
    source: str | os.PathLike[str],
    base_link: str | None,
    sensor_link: str,
    *,
    name_for_errors: str,
) -> Chain:
    """The serial chain of a URDF from ``base_link`` to ``sensor_link``.

    See the module docstring for the subset read, the conventions and the checks.

    Parameters
    ----------
    source : str or os.PathLike
        Path of the URDF file.
    base_link : str or None
        Link whose frame is the base frame; None for the URDF's unique root link.
    sensor_link : str
        Link whose frame is the flange (the frame the sensor measures in).
    name_for_errors : str
        How error messages name the file (e.g. the path as the user wrote it).

    Returns
    -------
    Chain
        Joints (``ChainJoint`` named as in the URDF, kind ``"angle"`` for revolute and
        continuous, ``"length"`` for prismatic) in chain order from base to sensor;
        six error parameters per joint (``<joint>_dx`` … ``<joint>_rz``), nominal 0.

    Raises
    ------
    InputError
        One line naming the file and the culprit: an unreadable, oversized or non-XML
        file, a DOCTYPE/ENTITY declaration, a broken tree, an unknown ``base_link`` or
        ``sensor_link``, ``sensor_link`` not below ``base_link``, several roots with no
        ``base_link``, a mimic / floating / planar / unknown joint on the chain, a bad
        number, zero axis or missing limit on the chain, no actuated joint on the chain.
    """
    file = name_for_errors
    root = parse_xml(read_urdf_bytes(source, file), file)
    links, parent_joint = read_structure(root, file)
    if not links:
        raise InputError(f"{file}: the URDF has no <link>")
    if sensor_link not in links:
        raise InputError(f"{file}: sensor_link '{sensor_link}' is not a link of the URDF")
    if base_link is None:
        roots = [link for link in links if link not in parent_joint]
        if len(roots) != 1:
            raise InputError(f"{file}: the URDF has {len(roots)} root links ({', '.join(repr(r) for r in roots)}); name base_link")
        base_link = roots[0]
    elif base_link not in links:
        raise InputError(f"{file}: base_link '{base_link}' is not a link of the URDF")

    path: list[UrdfJoint] = []
    link = sensor_link
    while link != base_link:
        if link not in parent_joint:
            raise InputError(f"{file}: sensor_link '{sensor_link}' is not below base_link '{base_link}'")
        path.append(parent_joint[link])
        link = parent_joint[link].parent
    path.reverse()

    steps: list[Step] = []
    joints: list[ChainJoint] = []
    params: list[Parameter] = []
    for joint in path:
        where = f"{file}: joint '{joint.name}'"
        element = joint.element
        if joint.type not in ("revolute", "continuous", "prismatic", "fixed"):
            what = "an unknown joint type" if joint.type not in URDF_JOINT_TYPES else "not supported on the chain"
            raise InputError(f"{where} on the chain to '{sensor_link}' is type '{joint.type}': {what} (revolute, continuous, prismatic and fixed are)")
        if element.find("mimic") is not None:
            raise InputError(f"{where} on the chain to '{sensor_link}' is a mimic joint: not supported (every chain joint must be independent)")
        origin = _origin(element, where)
        steps.append(origin)
        if joint.type == "fixed":
            continue
        axis = _axis(element, where)
        lower, upper = _limits(element, joint.type, where)
        group = f"joint {joint.name}"
        for label, unit_axis in _ERROR_AXES:
            params.append(Parameter(f"{joint.name}_d{label}", group, "length", 0.0))
            steps.append(Motion("translation", unit_axis, 0.0, parameter=len(params) - 1))
        for label, unit_axis in _ERROR_AXES:
            params.append(Parameter(f"{joint.name}_r{label}", group, "angle", 0.0))
            steps.append(Motion("rotation", unit_axis, 0.0, parameter=len(params) - 1))
        kind: Literal["angle", "length"] = "length" if joint.type == "prismatic" else "angle"
        steps.append(Motion("translation" if kind == "length" else "rotation", axis, 0.0, joint=len(joints)))
        joints.append(ChainJoint(joint.name, kind, lower, upper))
    if not joints:
        raise InputError(f"{file}: no revolute, continuous or prismatic joint between base_link '{base_link}' and sensor_link '{sensor_link}'")
    return Chain(tuple(steps), tuple(joints), tuple(params))


__all__ = ["MAX_URDF_BYTES", "URDF_JOINT_TYPES", "UrdfJoint", "chain_from_urdf", "parse_xml", "read_structure", "read_urdf_bytes", "rpy_matrix"]
