"""A joint map found from what the bone names mean, across the naming families users meet (no bpy).

A name is split into words (camel case, digits, separators; a namespace such as `mixamorig:` or a
leading `Bip01` dropped). Its side is a word (`L`, `Left`, `l_`, `.R`, `_r`) or a glued `l`/`r`
before a part word (`lThigh`, `lfemur`, `LHipJoint`); its part is the words that remain, joined:
`UpLeg`/`Thigh`/`UpperLeg`/`femur` mean the hip joint, `Leg`/`Shin`/`Calf`/`LowerLeg`/`tibia` the knee,
and so on (PARTS). Where several bones mean one joint the stronger word wins (`wrist` over `hand`),
then the bone nearest the root (`Neck` before `Neck1`, `lowerneck` before `upperneck`). A limb name
with no side (`Thigh`, `Thigh.001`) takes the side its rest head lies on (+X is the character's left in
Blender). `Shoulder` is the collar on a side that also has an upper-arm word (Mixamo, Unity) and the
upper arm on a side that has a collar word (`LeftCollar`, `LeftShoulder`). The family is named from
the words found.
"""
from __future__ import annotations

import re

import numpy as np

from ...model.skeleton import SMPLX22
from .arrays import RigArrays

_NAMESPACE = re.compile(r"^.*[:|]")
_WORDS = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
_VENDOR_WORDS = {"mixamorig", "bip", "biped"}
_SIDES = {"l": "left", "left": "left", "lft": "left", "r": "right", "right": "right", "rt": "right"}

# part word -> (model joint without side, strength: lower wins); sided parts only on a side.
SIDED_PARTS = {
    "upleg": ("hip", 0), "upperleg": ("hip", 0), "thigh": ("hip", 0), "femur": ("hip", 0),
    "legupper": ("hip", 0), "hip": ("hip", 1),
    "leg": ("knee", 1), "lowerleg": ("knee", 0), "shin": ("knee", 0), "calf": ("knee", 0),
    "tibia": ("knee", 0), "knee": ("knee", 1), "leglower": ("knee", 0),
    "foot": ("ankle", 0), "ankle": ("ankle", 0),
    "toe": ("foot", 0), "toes": ("foot", 0), "toebase": ("foot", 0), "ball": ("foot", 0),
    "collar": ("collar", 0), "clavicle": ("collar", 0), "clav": ("collar", 0),
    "arm": ("shoulder", 1), "upperarm": ("shoulder", 0), "humerus": ("shoulder", 0),
    "shldr": ("shoulder", 0), "uparm": ("shoulder", 0), "armupper": ("shoulder", 0),
    "forearm": ("elbow", 0), "lowerarm": ("elbow", 0), "radius": ("elbow", 0), "elbow": ("elbow", 1),
    "armlower": ("elbow", 0),
    "wrist": ("wrist", 0), "hand": ("wrist", 1),
}
CENTRE_PARTS = {"hips": ("pelvis", 0), "pelvis": ("pelvis", 0), "hip": ("pelvis", 1),
                "neck": ("neck", 0), "lowerneck": ("neck", 0), "upperneck": ("neck", 1),
                "head": ("head", 0)}
# The families, by a word only they use (first match wins).
FAMILIES = (
    ({"femur", "humerus", "tibia"}, "CMU / Acclaim ASF names"),
    ({"shldr"}, "Daz / Poser names"),
    ({"hipjoint", "upleg"}, "CMU BVH, MotionBuilder names"),
    ({"hipjoint", "hip"}, "CMU BVH, 3ds Max names"),
    ({"upperleg"}, "Unity humanoid names"),
    ({"lowerleg"}, "Unity humanoid names"),
    ({"calf"}, "Unreal / 3ds Max Biped names"),
    ({"upleg"}, "Mixamo names"),
)


def name_words(name: str) -> tuple[str | None, str]:
    """(side "left"/"right"/None, part key) of a bone name: "LeftUpLeg" → ("left", "upleg")."""
    words = [w.lower() for w in _WORDS.findall(_NAMESPACE.sub("", name))]
    while words and (words[0] in _VENDOR_WORDS or words[0].isdigit()):
        words.pop(0)
    side = None
    rest = []
    for k, w in enumerate(words):
        if w in _SIDES and side is None and (k == 0 or k == len(words) - 1 or words[k - 1].isdigit()):
            side = _SIDES[w]
        elif not w.isdigit():
            rest.append(w)
    part = "".join(rest)
    if side is None and part[:1] in ("l", "r") and part[1:] in SIDED_PARTS | {"hipjoint": 0}:
        side, part = _SIDES[part[0]], part[1:]
    return side, part


def _family(parts: set[str]) -> str:
    for words, label in FAMILIES:
        if words <= parts:
            return label
    return "humanoid names"


def detect_by_meaning(rig: RigArrays) -> tuple[str, dict[str, str]]:
    """(family, {model joint: bone name}) read from what the rig's bone names mean."""
    depth = np.array([len(rig.ancestors(b)) for b in range(len(rig.names))])
    parsed = []
    for b, (side, part) in enumerate(name_words(n) for n in rig.names):
        limb = (part in SIDED_PARTS or part == "shoulder") and part not in CENTRE_PARTS
        if side is None and limb and abs(rig.heads[b][0]) > 0.01:     # no side in the name: where it is
            side = "left" if rig.heads[b][0] > 0 else "right"
        parsed.append((side, part))
    candidates: dict[str, list] = {}
    collar_word = {s for s, p in parsed if s and SIDED_PARTS.get(p, ("",))[0] == "collar"}
    for b, (side, part) in enumerate(parsed):
        if side is None:
            role = CENTRE_PARTS.get(part)
            joint = role and role[0]
        else:
            role = SIDED_PARTS.get(part)
            if part == "shoulder":
                role = ("shoulder", 0) if side in collar_word else ("collar", 1)
            joint = role and f"{side}_{role[0]}"
        if joint:
            candidates.setdefault(joint, []).append((role[1], int(depth[b]), b))
    joints = {j: rig.names[min(c)[2]] for j, c in candidates.items()}
    for side in ("left", "right"):             # no toe bone: the foot's tail (a BVH End Site)
        ankle = joints.get(f"{side}_ankle")
        if f"{side}_foot" not in joints and ankle is not None and f"{ankle}_end" in rig.names:
            joints[f"{side}_foot"] = f"{ankle}_end"
    _name_a_three_bone_spine(rig, joints)
    return _family({p for _, p in parsed}), joints


def _name_a_three_bone_spine(rig: RigArrays, joints: dict) -> None:
    """spine1-3 are the chain's bones when exactly three lie between the pelvis and the neck, each
    starting apart from the last (CMU's lower back starts on the pelvis: there they are interpolated)."""
    if "pelvis" not in joints or "neck" not in joints:
        return
    pelvis, neck = rig.index(joints["pelvis"]), rig.index(joints["neck"])
    up = rig.ancestors(neck)
    if pelvis not in up or up.index(pelvis) != 3:
        return
    chain = [pelvis, *reversed(up[:3]), neck]
    gaps = np.linalg.norm(np.diff(rig.heads[chain], axis=0), axis=1)
    if gaps.min() > 0.05 * gaps.sum():
        for j, b in zip(("spine1", "spine2", "spine3"), chain[1:4]):
            joints[j] = rig.names[b]


def covers(joints: dict) -> bool:
    """Whether a map names every joint that cannot be interpolated."""
    return all(j in joints for j in SMPLX22.joints if not j.startswith("spine"))
