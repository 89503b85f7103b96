"""Joint maps: which rig bone stands for which model joint (docs/joint_maps.md).

Plain Python and numpy (no bpy), so tests call it directly. A model joint is the rest/posed *head* of
its bone. Spine joints the rig does not name one to one are interpolated along the rig's spine chain
(the bones between the pelvis and the neck bone) at fixed arc-length fractions, so every model joint
is a fixed linear combination of bone heads: `joints = weights @ heads`.

Maps come from the presets in `presets/*.json` (auto-detected by normalised bone names) or from a
user-editable JSON file of the same format: {"skeleton": "smplx22", "joints": {"pelvis": "Hips", ...}}.
"""
from __future__ import annotations

import functools
import json
import os
import re
from dataclasses import dataclass, field

import numpy as np

from ...model.skeleton import SMPLX22, Skeleton
from ..errors import ForecastError
from . import bone_names
from .arrays import RigArrays

PRESET_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "presets")
FILE_FORMAT = "contact_forecast.joint_map"

SPINE_JOINTS = ("spine1", "spine2", "spine3")
# Where the SMPL-X mean body's spine joints sit along its pelvis → neck polyline (arc-length fractions,
# approximate): used when a rig has 2 or 4-6 spine bones, or a preset does not name them.
SPINE_FRACTIONS = {"spine1": 0.21, "spine2": 0.46, "spine3": 0.58}

_SEPARATORS = re.compile(r"[\s.\-]+")


def normalize_bone_name(name: str, prefix: str | None = None) -> str:
    """Lower case, spaces/dots/dashes → "_", and a vendor prefix (a regex, e.g. mixamorig\\d*[:_]?) removed."""
    if prefix:
        name = re.sub(f"^(?:{prefix})", "", name, flags=re.IGNORECASE)
    return _SEPARATORS.sub("_", name.strip()).lower()


@dataclass(frozen=True)
class JointMapSpec:
    """A joint map as written in a preset or a user's JSON file (bone names, not yet checked on a rig)."""
    id: str
    name: str
    joints: dict            # model joint name -> bone name
    skeleton: str = "smplx22"
    prefix: str = ""        # regex stripped from rig bone names before matching
    description: str = ""
    rigify: bool = False    # a Rigify generated rig: read from its DEF- bones, keyed on its FK controls (rigify.py)
    priority: int = 100
    path: str = ""          # the file it came from

    def to_json(self) -> dict:
        data = {"format": FILE_FORMAT, "version": 1, "skeleton": self.skeleton, "id": self.id,
                "name": self.name, "joints": dict(self.joints)}
        if self.prefix:
            data["prefix"] = self.prefix
        if self.description:
            data["description"] = self.description
        return data


def _spec_from_json(data, path: str) -> JointMapSpec:
    where = f"joint map {path}"
    if not isinstance(data, dict) or not isinstance(data.get("joints"), dict):
        raise ForecastError(f"{where}: expected a JSON object with a \"joints\" object mapping model joint "
                            f"names to bone names, e.g. {{\"joints\": {{\"pelvis\": \"Hips\"}}}}")
    skeleton = data.get("skeleton", "smplx22")
    if skeleton != SMPLX22.name:
        raise ForecastError(f"{where}: is for the {skeleton!r} skeleton; the add-on maps rigs to "
                            f"{SMPLX22.name!r} (the 22 SMPL-X body joints)")
    unknown = sorted(set(data["joints"]) - set(SMPLX22.joints))
    if unknown:
        raise ForecastError(f"{where}: unknown joint names {', '.join(unknown)}; the joints are "
                            f"{', '.join(SMPLX22.joints)}")
    bad = [j for j, b in data["joints"].items() if not isinstance(b, str) or not b]
    if bad:
        raise ForecastError(f"{where}: joints {', '.join(bad)} need a bone name (a non-empty string)")
    kinds = {"prefix": (str, "a string (a regular expression)"), "id": (str, "a string"), "name": (str, "a string"),
             "description": (str, "a string"), "rigify": (bool, "true or false"), "priority": (int, "a whole number")}
    for key, (kind, what) in kinds.items():
        value = data.get(key)
        if value is not None and (not isinstance(value, kind) or (kind is int and isinstance(value, bool))):
            raise ForecastError(f"{where}: \"{key}\" is {json.dumps(value)}; it must be {what}")
    prefix = data.get("prefix") or ""
    try:
        re.compile(prefix)
    except re.error as e:
        raise ForecastError(f"{where}: \"prefix\" is not a valid regular expression ({e})") from None
    name = os.path.splitext(os.path.basename(path))[0]
    return JointMapSpec(id=data.get("id") or name, name=data.get("name") or name,
                        joints=dict(data["joints"]), skeleton=skeleton, prefix=prefix,
                        description=data.get("description") or "", rigify=bool(data.get("rigify", False)),
                        priority=data.get("priority", 100), path=path)


def read_joint_map_file(path: str) -> JointMapSpec:
    """A user's JSON joint map; ForecastError naming the file when it cannot be used."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise ForecastError(f"joint map {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ForecastError(f"joint map {path}: cannot be read ({e})") from None
    except json.JSONDecodeError as e:
        raise ForecastError(f"joint map {path}: is not valid JSON (line {e.lineno}: {e.msg})") from None
    return _spec_from_json(data, path)


def write_joint_map_file(path: str, spec: JointMapSpec) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(spec.to_json(), fh, indent=2)
        fh.write("\n")


@functools.cache
def presets() -> tuple[JointMapSpec, ...]:
    """The shipped presets, in detection priority order."""
    found = []
    for name in sorted(os.listdir(PRESET_DIR)):
        if name.endswith(".json"):
            found.append(read_joint_map_file(os.path.join(PRESET_DIR, name)))
    return tuple(sorted(found, key=lambda s: (s.priority, s.id)))


def preset(preset_id: str) -> JointMapSpec:
    for spec in presets():
        if spec.id == preset_id:
            return spec
    raise ForecastError(f"unknown joint map preset {preset_id!r}; the presets are "
                        f"{', '.join(s.id for s in presets())}")


def match_bones(spec: JointMapSpec, rig: RigArrays) -> dict[str, int]:
    """Joint name → bone index for every joint of `spec` whose bone the rig has (normalised names)."""
    by_name: dict[str, int] = {}
    for i, bone in enumerate(rig.names):
        by_name.setdefault(normalize_bone_name(bone, spec.prefix), i)
    found = {}
    for joint, bone in spec.joints.items():
        i = by_name.get(normalize_bone_name(bone, spec.prefix))
        if i is not None:
            found[joint] = i
    return found


def detect_joint_map(rig: RigArrays) -> tuple[JointMapSpec, dict[str, int]]:
    """The preset whose bone names the rig matches best (most joints; ties by preset priority), or the
    map read from what the names mean (bone_names.py) where no preset names all 22 and it finds every
    joint that cannot be interpolated."""
    scored = [(len(match_bones(s, rig)), -s.priority, s) for s in presets()]
    count, _, best = max(scored, key=lambda t: (t[0], t[1]))
    if count < SMPLX22.num_joints:
        family, joints = bone_names.detect_by_meaning(rig)
        if bone_names.covers(joints):
            best = JointMapSpec(id="by_meaning", name=family, joints=joints, priority=1000,
                                description="found from what the bone names mean")
    return best, match_bones(best, rig)


@dataclass
class ResolvedJointMap:
    """A joint map checked against one rig."""
    spec: JointMapSpec
    bones: dict                 # joint -> bone name, joints read from one bone head
    interpolated: tuple         # spine joints read along the spine chain
    spine_chain: list           # bone names from the pelvis bone to the neck bone (both included)
    chain_fractions: np.ndarray  # arc-length fraction of each chain bone's head, 0 (pelvis) … 1 (neck)
    weights: np.ndarray         # [J, B]: joints = weights @ bone heads
    warnings: list = field(default_factory=list)

    @property
    def skeleton(self) -> Skeleton:
        return SMPLX22

    def spine_fractions(self) -> np.ndarray:
        """[5] fractions of pelvis, spine1, spine2, spine3, neck along the rig's spine chain."""
        return _model_spine_fractions(self)

    def joints_from_heads(self, heads: np.ndarray) -> np.ndarray:
        """Bone heads [..., B, 3] → model joints [..., J, 3] (same space)."""
        return np.einsum("jb,...bc->...jc", self.weights, heads)


def _model_spine_fractions(m: ResolvedJointMap) -> np.ndarray:
    out = [0.0]
    for j in SPINE_JOINTS:
        if j in m.bones:
            out.append(float(m.chain_fractions[m.spine_chain.index(m.bones[j])]))
        else:
            out.append(SPINE_FRACTIONS[j])
    out.append(1.0)
    return np.array(out)


def _polyline_weights(fractions: np.ndarray, f: float) -> np.ndarray:
    """Weights over polyline vertices at arc-length fractions `fractions` giving the point at `f`."""
    w = np.zeros(len(fractions))
    k = int(np.clip(np.searchsorted(fractions, f, side="right") - 1, 0, len(fractions) - 2))
    span = fractions[k + 1] - fractions[k]
    t = 0.0 if span <= 0 else float(np.clip((f - fractions[k]) / span, 0.0, 1.0))
    w[k], w[k + 1] = 1.0 - t, t
    return w


def bind_joint_map(spec: JointMapSpec, rig: RigArrays, rig_name: str = "the armature") -> ResolvedJointMap:
    """Check `spec` against `rig`: every joint found (spine joints may be interpolated), hierarchy sane.

    Raises ForecastError naming the missing joints and the bones it looked for.
    """
    found = match_bones(spec, rig)
    required = [j for j in SMPLX22.joints if j not in SPINE_JOINTS]
    missing = [j for j in required if j not in found]
    if missing:
        looked = ", ".join(f"{j} ({spec.joints[j]!r})" if j in spec.joints else f"{j} (not in the map)"
                           for j in missing)
        raise ForecastError(f"Joint map {spec.name!r} does not fit {rig_name}: no bone for {looked}. "
                            f"Choose another joint map, or a JSON joint map file that names these bones")
    used = {}
    for j, i in found.items():
        if i in used:
            raise ForecastError(f"Joint map {spec.name!r}: bone {rig.names[i]!r} of {rig_name} is mapped to "
                                f"both {used[i]} and {j}; each joint needs its own bone")
        used[i] = j

    pelvis, neck = found["pelvis"], found["neck"]
    up = rig.ancestors(neck)
    if pelvis not in up:
        raise ForecastError(f"{rig_name}: the neck bone {rig.names[neck]!r} is not below the pelvis bone "
                            f"{rig.names[pelvis]!r} in the bone hierarchy; the spine must run from the "
                            f"pelvis bone to the neck bone")
    chain = [pelvis] + list(reversed(up[:up.index(pelvis)])) + [neck]
    pts = rig.heads[chain]
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if seg.sum() <= 0:
        raise ForecastError(f"{rig_name}: the pelvis and neck bones {rig.names[pelvis]!r} and "
                            f"{rig.names[neck]!r} start at the same point in the rest pose")
    fractions = np.concatenate([[0.0], np.cumsum(seg) / seg.sum()])

    spine_found = [found.get(j) for j in SPINE_JOINTS]
    direct_spine = all(i is not None for i in spine_found) and chain[1:-1] == spine_found
    bones = {j: rig.names[i] for j, i in found.items() if j not in SPINE_JOINTS or direct_spine}
    interpolated = () if direct_spine else SPINE_JOINTS
    warnings = []
    if not direct_spine:
        named = [j for j in SPINE_JOINTS if found.get(j) is not None]
        why = (f"the rig's spine has {len(chain) - 2} bones between {rig.names[pelvis]!r} and "
               f"{rig.names[neck]!r}" if named else "the joint map names no spine bones")
        warnings.append(f"spine1-3 are interpolated along the spine chain ({why})")

    weights = np.zeros((SMPLX22.num_joints, len(rig.names)))
    for j, name in bones.items():
        weights[SMPLX22.index(j), rig.index(name)] = 1.0
    for j in interpolated:
        weights[SMPLX22.index(j), chain] = _polyline_weights(fractions, SPINE_FRACTIONS[j])
    return ResolvedJointMap(spec=spec, bones=bones, interpolated=interpolated,
                            spine_chain=[rig.names[i] for i in chain], chain_fractions=fractions,
                            weights=weights, warnings=warnings)


def chain_target_weights(m: ResolvedJointMap) -> np.ndarray:
    """[C, J]: where each spine chain bone's head should go, as a combination of model joints.

    The inverse of the read-out: a chain bone at arc-length fraction g of the rig's chain follows the
    model's pelvis → spine1-3 → neck polyline at the same fraction (exact for one-to-one spine maps).
    """
    model_fr = m.spine_fractions()
    idx = [SMPLX22.index(j) for j in ("pelvis",) + SPINE_JOINTS + ("neck",)]
    out = np.zeros((len(m.spine_chain), SMPLX22.num_joints))
    for c, g in enumerate(m.chain_fractions):
        out[c, idx] = _polyline_weights(model_fr, float(g))
    return out


# -- pose validation ------------------------------------------------------------------------------------

def validate_pose(m: ResolvedJointMap, joints: np.ndarray, rig_name: str = "the armature",
                  mirrored: bool = False) -> list[str]:
    """Check the mapped joints [F, J, 3] (or [J, 3]) of any poses — the evaluated past, the current pose —
    by what holds in every pose: no bone of zero length, the spine in order from pelvis to head along
    the pelvis → neck axis, the left hip and shoulder on the character's left (from where the feet
    point; `mirrored`: the joints are of a mirrored object). Not by the rest pose, which capture rigs
    often store with every bone along one axis. Raises ForecastError for a map that cannot be right;
    returns warnings."""
    sk = SMPLX22
    x = np.asarray(joints, np.float64).reshape(-1, sk.num_joints, 3)
    x = x[np.isfinite(x).all(axis=(1, 2))]      # NaN poses are refused where they are read, with their frame
    if not len(x):
        return []
    j = sk.index

    def bone(name):
        return repr(m.bones[name]) if name in m.bones else f"(interpolated {name})"

    up = x[:, j("neck")] - x[:, j("pelvis")]
    height = np.linalg.norm(up, axis=-1)
    if np.median(height) <= 0:
        raise ForecastError(f"{rig_name}: pelvis and neck are at the same point")
    up = up / np.maximum(height, 1e-12)[:, None]
    problems = []
    parents, children = [p for p, _ in sk.bones], [c for _, c in sk.bones]
    lengths = np.median(np.linalg.norm(x[:, children] - x[:, parents], axis=-1), axis=0)
    for (p, c), length in zip(sk.bones, lengths):
        if length < 1e-4 * np.median(height):
            problems.append(f"{sk.joints[c]} {bone(sk.joints[c])} sits on {sk.joints[p]} {bone(sk.joints[p])}")
    order = ("pelvis", "spine1", "spine2", "spine3", "neck", "head")
    h = {name: np.einsum("fc,fc->f", x[:, j(name)], up) for name in order}
    for a, b in zip(order, order[1:]):
        if np.mean(h[a] < h[b]) < 0.5:
            problems.append(f"{b} {bone(b)} is not above {a} {bone(a)}")
    toes = (x[:, j("left_foot")] - x[:, j("left_ankle")]) + (x[:, j("right_foot")] - x[:, j("right_ankle")])
    forward = toes - np.einsum("fc,fc->f", toes, up)[:, None] * up
    seen = np.linalg.norm(forward, axis=-1) > 1e-3 * height
    if seen.any():
        left = np.cross(up[seen], forward[seen]) * (-1.0 if mirrored else 1.0)
        for part in ("hip", "shoulder"):
            lp, rp = f"left_{part}", f"right_{part}"
            if np.mean(np.einsum("fc,fc->f", x[seen, j(lp)] - x[seen, j(rp)], left) < 0) > 0.5:
                problems.append(f"left and right look swapped: {lp} {bone(lp)} is on the character's "
                                f"right of {rp} {bone(rp)}")
    if problems:
        raise ForecastError(f"Joint map {m.spec.name!r} does not fit the pose of {rig_name}: "
                            + "; ".join(problems[:4]) + ". Check the joint map")
    warnings = []
    by_bone = {(sk.joints[p], sk.joints[c]): length for (p, c), length in zip(sk.bones, lengths)}
    for (p, c), length in by_bone.items():
        if c.startswith("left_"):
            other = by_bone[(p.replace("left_", "right_"), c.replace("left_", "right_"))]
            if abs(length - other) > 0.3 * max(length, other):
                warnings.append(f"the left and right {c[5:]} bones differ in length by more than 30 % "
                                f"({length:.3g} and {other:.3g})")
    return warnings
