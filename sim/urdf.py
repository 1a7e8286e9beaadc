"""Any serial arm from a URDF file, read with yourdfpy (never our own XML parsing).

The chain is the path from a ``base`` link down to a ``tip`` link, named as every IK library lets
the user name them (``--base LINK --tip LINK``, ``chain_spec``): a tree's longest chain is not
always the arm (it may end on a gripper's jaw).  Unnamed, the base is the root link and the tip
the end of the root-to-leaf path with the most revolute/continuous joints below the base (mimic
joints do not count: they are not independent); paths that tie with the same joints (a gripper's
fingers, a TCP frame) end where they part, ties with different joints are refused as ambiguous.
Joints off the chain are ignored; the arm's frame is the base link's.  Fixed joints fold into
the next joint's offset (or, after the last revolute, into the tool transform).
Prismatic, planar, floating and mimic joints on the chain are refused: arph's agents
step angles, one independent joint each.

Defaults: a continuous joint gets ±180° (every orientation); a joint without a
``velocity`` (or with ``velocity="0"``, as CAD exporters write when unknown) gets
``DEFAULT_SPEED`` rad/s (``sim/model_files.py``).  Every joint places the end effector (``position_joints``
empty).  Meshes are never loaded, so a URDF whose mesh files are missing still loads.

The result keeps the bounds of ``sim/model_files.py`` (``check_arm``), with one difference: a
revolute joint's limits beyond one turn either way are clamped to ±2π, not refused.
Exporters write huge limits (±1e16, ±3.4e38) for a joint that turns freely and ±2π
rounded outwards (6.28318530718) for two full turns; both mean "as far as it goes".
Non-finite limits, and limits that leave no motion once clamped, are still refused.

A file is parsed once per content: the result is cached as exact JSON (keyed by the
file's SHA-256), because importing yourdfpy (it pulls in trimesh and scipy) costs
every process about a second of CPU, and ``arph up`` starts one per joint at once: on
two cores they missed the supervisor's start-up heartbeat and were killed as hung.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from arph.sim.arm import Arm, ArmError
from arph.sim.kinematics import SpatialChain
from arph.sim.model_files import check_arm, check_transform, unit_axis
from arph.sim.model_text import MAX_TURN_RAD, one_line, speed_or_default

TURNING = ("revolute", "continuous")
REFUSED = ("prismatic", "planar", "floating")
CACHE_FORMAT = b"arph-urdf-3\n"  # change it when the conversion changes: old entries then miss


def arm_from_urdf(path: str | Path, base: str | None = None, tip: str | None = None) -> Arm:
    """The serial arm in a URDF file, from link ``base`` to link ``tip`` (module docstring); ``ArmError``
    names what makes it unusable.  Both ways to it, the cache and the parse, end in ``check_arm``: a cache
    entry that fails it is parsed afresh, which says why."""
    path = Path(path)
    if not path.is_file():
        raise ArmError(f"{path}: no such file")
    try:
        content = path.read_bytes()
    except OSError as exc:
        raise ArmError(f"{path}: cannot read it: {exc.strerror}") from None
    chain = f"{base or ''}\n{tip or ''}\n".encode()
    cached = cache_dir() / f"{hashlib.sha256(CACHE_FORMAT + chain + content).hexdigest()}.json"
    try:
        return check_arm(_from_json(json.loads(cached.read_text())), str(path))
    except (OSError, ValueError, KeyError, TypeError):  # ArmError is a ValueError
        pass  # not cached yet, unreadable or not a usable arm: parse
    arm = check_arm(_convert(path, base, tip), str(path))
    try:  # atomically: the swarm's processes may read it while it is written
        cached.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=cached.parent, suffix=".tmp", delete=False) as f:
            json.dump(_to_json(arm), f)
        os.replace(f.name, cached)
    except OSError:
        pass  # a read-only home only costs the parse next time
    return arm


def chain_elements(path: str | Path, base: str | None = None, tip: str | None = None) -> list[str]:
    """The chain of ``arm_from_urdf(path, base, tip)`` as its links and joints in turn, named from the base link
    to the tip link: what another IK library is told (``arph.bench.tracik_peer``, ``ikpy_peer``)."""
    path = Path(path)
    chain = _chain(path, _read(path), base, tip)
    return [chain[0].parent, *(name for j in chain for name in (j.name, j.child))]


def cache_dir() -> Path:
    """``$XDG_CACHE_HOME/arph/urdf`` (default ``~/.cache``)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "arph" / "urdf"


def _to_json(arm: Arm) -> dict:
    c = arm.chain
    return {"name": arm.name, "joints": list(arm.joints), "offsets": c.offsets.tolist(), "axes": c.axes.tolist(),
            "tool": c.tool.tolist(), "lower": arm.lower.tolist(), "upper": arm.upper.tolist(),
            "max_speed": arm.max_speed.tolist()}  # fmt: skip


def _from_json(d: dict) -> Arm:
    chain = SpatialChain(np.array(d["offsets"], float), np.array(d["axes"], float), np.array(d["tool"], float))
    limits = (np.array(d[k], float) for k in ("lower", "upper", "max_speed"))
    return Arm(d["name"], tuple(d["joints"]), chain, *limits)


def _convert(path: Path, base: str | None = None, tip: str | None = None) -> Arm:
    """Parse and convert, no cache."""
    robot = _read(path)
    name = robot.name or path.stem
    joints = robot.joints
    for j in joints:
        if j.type not in TURNING + REFUSED + ("fixed",):
            kind = "no type" if j.type is None else f"type {j.type!r}"
            raise ArmError(
                f"{path}: joint {j.name!r} has {kind}; URDF types are revolute, continuous, prismatic, fixed, floating, planar"
            )
    chain = _chain(path, robot, base, tip)
    offsets, axes, lower, upper, speed = [], [], [], [], []
    pending = np.eye(4)  # fixed transforms since the last joint frame
    for j in chain:
        if j.origin is not None:
            check_transform(j.origin, f"{path}: joint {j.name!r}: its origin")
            pending = pending @ np.asarray(j.origin, float)
        if j.type == "fixed":
            continue
        above = f"; a --tip above it: {_names(k.parent for k in chain[1 : chain.index(j) + 1])}"
        if j.type in REFUSED:
            raise ArmError(f"{path}: joint {j.name!r} is {j.type}; arph drives revolute and continuous joints only{above}")
        if j.mimic is not None:
            raise ArmError(f"{path}: joint {j.name!r} mimics {j.mimic.joint!r}; arph's joints move independently{above}")
        axis = unit_axis(j.axis, f"{path}: joint {j.name!r}")
        lo, hi, v = _limits(path, j)
        offsets.append(pending)
        axes.append(axis)
        lower.append(lo)
        upper.append(hi)
        speed.append(v)
        pending = np.eye(4)
    names = tuple(j.name for j in chain if j.type in TURNING)
    return Arm(
        name,
        names,
        SpatialChain(np.stack(offsets), np.array(axes), pending),
        np.array(lower),
        np.array(upper),
        np.array(speed),
    )


def _read(path: Path):
    """The parsed robot; a malformed file fails here, with the parser's own message."""
    try:
        from lxml import etree
        from yourdfpy import URDF
    except ImportError:
        raise ArmError("URDF arms need yourdfpy: pip install 'arph[urdf]'") from None
    # yourdfpy silently recovers from broken XML (keeping what parsed); a truncated file
    # must be refused instead, so the XML is checked strictly first.
    try:
        root = etree.parse(str(path)).getroot()
    except etree.XMLSyntaxError as exc:
        raise ArmError(f"{path}: not valid XML: {one_line(str(exc))}") from None
    if root.tag != "robot":
        raise ArmError(f"{path}: the root element is <{root.tag}>, not <robot>: not a URDF")
    try:
        with warnings.catch_warnings():  # an rpy of inf has a nan cosine: refused below, not a warning on stderr
            warnings.simplefilter("ignore", RuntimeWarning)
            urdf = URDF.load(str(path), build_scene_graph=False, build_collision_scene_graph=False, load_meshes=False)
    except Exception as exc:  # yourdfpy raises whatever its parsing hits (KeyError, ValueError, ...)
        raise ArmError(f"{path}: yourdfpy cannot read it: {type(exc).__name__}: {one_line(str(exc))}") from None
    return urdf.robot


def _chain(path: Path, robot, base: str | None = None, tip: str | None = None) -> list:
    """The joints from ``base`` (default the root link) to ``tip`` (default the end of the longest revolute
    chain below the base): module docstring."""
    links = {link.name for link in robot.links}
    children: dict[str, list] = {}
    parent_of: dict[str, str] = {}
    for j in robot.joints:
        for end in (j.parent, j.child):
            if end not in links:
                raise ArmError(f"{path}: joint {j.name!r} names link {end!r}, which is not defined")
        if j.child in parent_of:
            raise ArmError(f"{path}: link {j.child!r} is the child of two joints ({parent_of[j.child]!r}, {j.name!r})")
        parent_of[j.child] = j.name
        children.setdefault(j.parent, []).append(j)
    roots = sorted(links - set(parent_of))
    if len(roots) != 1:
        what = ", ".join(roots) if roots else "none (the joints form a loop)"
        raise ArmError(f"{path}: a URDF tree has one root link; found {what}")
    for name, link in (("--base", base), ("--tip", tip)):
        if link is not None and link not in links:
            raise ArmError(f"{path}: {name} {link!r} is no link of {robot.name!r}; its links: {_names(links)}")
    base = base or roots[0]
    joint_of = {j.name: j for j in robot.joints}
    if tip is not None:
        up, link = [], tip
        while link != base and link in parent_of:
            up.append(joint_of[parent_of[link]])
            link = up[-1].parent
        if link != base or tip == base:
            below = _below(base, children)
            detail = f"the links below it: {_names(below)}" if below else "it has no links below it"
            raise ArmError(f"{path}: --tip {tip!r} is not below --base {base!r}; {detail}")
        if not any(j.type in TURNING for j in up):
            raise ArmError(f"{path}: no revolute or continuous joint between --base {base!r} and --tip {tip!r}")
        return up[::-1]

    paths: list[list] = []
    stack: list[tuple[str, list]] = [(base, [])]
    while stack:
        link, so_far = stack.pop()
        below = children.get(link, [])
        if not below:
            paths.append(so_far)
        stack.extend((j.child, so_far + [j]) for j in below)

    def driven(p: list) -> tuple[str, ...]:
        return tuple(j.name for j in p if j.type in TURNING and j.mimic is None)

    best = max(len(driven(p)) for p in paths)
    if best == 0:
        others = [f"{j.name} ({j.type})" for j in robot.joints if j.type != "fixed"]
        detail = f"; its movable joints: {', '.join(others)}" if others else ""
        raise ArmError(f"{path}: robot {robot.name!r} has no revolute chain below {base!r} (no revolute or continuous joint){detail}")
    longest = [p for p in paths if len(driven(p)) == best]
    if len({driven(p) for p in longest}) > 1:
        ends = ", ".join(sorted(p[-1].child for p in longest))
        raise ArmError(
            f"{path}: branching tree with no unique longest chain: {len(longest)} chains of {best} revolute joints (ending at {ends}); arph drives one serial chain"
        )
    shared = longest[0]
    for p in longest[1:]:
        n = next((i for i, (a, b) in enumerate(zip(shared, p, strict=False)) if a is not b), min(len(shared), len(p)))
        shared = shared[:n]
    return shared


def _below(link: str, children: dict[str, list]) -> list[str]:
    out, stack = [], [link]
    while stack:
        for j in children.get(stack.pop(), []):
            out.append(j.child)
            stack.append(j.child)
    return out


def _names(links, at_most: int = 12) -> str:
    """Link names for a message: sorted, the first ``at_most`` of them."""
    names = sorted(links)
    more = f", ... ({len(names) - at_most} more)" if len(names) > at_most else ""
    return ", ".join(names[:at_most]) + more


def _limits(path: Path, j) -> tuple[float, float, float]:
    """(lower, upper, max speed) in rad and rad/s, with the module's defaults and clamp."""
    limit = j.limit
    speed = speed_or_default(None if limit is None else limit.velocity)
    if j.type == "continuous":
        return -np.pi, np.pi, speed
    if limit is None:
        raise ArmError(f"{path}: revolute joint {j.name!r} has no <limit> (URDF requires lower and upper)")
    lo = 0.0 if limit.lower is None else float(limit.lower)  # URDF's default
    hi = 0.0 if limit.upper is None else float(limit.upper)
    clamped = [min(max(x, -MAX_TURN_RAD), MAX_TURN_RAD) for x in (lo, hi)]
    if not (np.isfinite(lo) and np.isfinite(hi) and clamped[0] < clamped[1]):
        raise ArmError(
            f"{path}: joint {j.name!r} cannot move: limits {lo:g}..{hi:g} rad are not finite with lower < upper within ±2π"
        )
    return clamped[0], clamped[1], speed
