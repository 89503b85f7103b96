"""Acclaim ASF skeletons and AMC motions: every bone joint's global position per frame.

ASF: `:units` (length: one file unit is 1/length inch, so metres per unit = 0.0254 / length; angle
deg or rad; mass ignored), `:root` (order, axis, position, orientation), `:bonedata` (direction,
length, axis + axis order, dof; limits ignored), `:hierarchy`. AMC: one block per frame, any subset
of a bone's dof per line, bones missing from a frame keep zero rotation.

Forward kinematics as the Acclaim format defines it: with C the bone's axis rotation and R its
motion rotation (both applied first-listed-axis first), a bone's global rotation is
M = M_parent C R C^-1 and its end is its start + length * M * direction (direction in the global
rest frame). A bone's joint is at its START (its parent's end); leaf bones also give "<bone>_end".
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .skeleton_motion import SkeletonMotion, euler_matrices, read_text

INCH = 0.0254
CMU_FPS = 120.0     # the capture rate of the CMU database; AMC files do not say theirs


@dataclass
class AsfBone:
    name: str
    direction: np.ndarray = field(default_factory=lambda: np.zeros(3))   # [3] unit, global rest frame
    length: float = 0.0                                                  # file units
    axis: np.ndarray = field(default_factory=lambda: np.zeros(3))        # [3] file angle units
    axis_order: str = "xyz"
    dof: tuple[str, ...] = ()                                            # e.g. ("rx", "rz"), AMC order
    parent: str = ""


@dataclass
class AsfSkeleton:
    bones: dict[str, AsfBone]          # "root" first, then parents before children
    metres_per_unit: float
    degrees: bool
    source: str = ""


def _sections(text: str) -> dict[str, list[list[str]]]:
    """':keyword' sections of an ASF file, each a list of token lines (comments dropped)."""
    sections, current = {}, None
    for line in text.splitlines():
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        if words[0].startswith(":"):
            current = sections.setdefault(words[0][1:].lower(), [])
            if len(words) > 1:
                current.append(words[1:])
        elif current is not None:
            current.append(words)
    return sections


def _root(lines: list[list[str]]) -> AsfBone:
    root = AsfBone("root")
    for words in lines:
        key, values = words[0].lower(), words[1:]
        if key == "order":
            root.dof = tuple(v.lower() for v in values)
        elif key == "axis":
            root.axis_order = values[0].lower()
        elif key == "position":
            root.direction = np.array(values[:3], np.float64)    # the root's rest position
        elif key == "orientation":
            root.axis = np.array(values[:3], np.float64)
    return root


def _bones(lines: list[list[str]], source: str) -> list[AsfBone]:
    bones, bone = [], None
    for words in lines:
        key = words[0].lower()
        if key == "begin":
            bone = AsfBone("")
        elif key == "end":
            bones.append(bone)
        elif key == "name":
            bone.name = words[1]
        elif key == "direction":
            bone.direction = np.array(words[1:4], np.float64)
        elif key == "length":
            bone.length = float(words[1])
        elif key == "axis":
            bone.axis, bone.axis_order = np.array(words[1:4], np.float64), words[4].lower()
        elif key == "dof":
            bone.dof = tuple(w.lower() for w in words[1:])
    if any(not b.name for b in bones):
        raise ValueError(f"{source}: a bone in :bonedata has no name")
    return bones


def _set_parents(bones: dict[str, AsfBone], lines: list[list[str]], source: str) -> dict[str, AsfBone]:
    """The bones with their parents set, reordered parents first (from :hierarchy)."""
    for words in lines:
        if words[0].lower() in ("begin", "end"):
            continue
        for child in words[1:]:
            if child not in bones or words[0] not in bones:
                raise ValueError(f"{source}: :hierarchy names an undefined bone in {' '.join(words)!r}")
            bones[child].parent = words[0]
    ordered, todo = {"root": bones["root"]}, [b for b in bones if b != "root"]
    while todo:
        ready = [b for b in todo if bones[b].parent in ordered]
        if not ready:
            raise ValueError(f"{source}: bones {', '.join(todo)} are not connected to the root")
        ordered.update((b, bones[b]) for b in ready)
        todo = [b for b in todo if b not in ordered]
    return ordered


def read_asf(path) -> AsfSkeleton:
    path = Path(path)
    sections = _sections(read_text(path))
    if "bonedata" not in sections or "root" not in sections:
        raise ValueError(f"{path} is not an ASF skeleton: it has no :root or :bonedata section")
    units = {w[0].lower(): w[1] for w in sections.get("units", []) if len(w) > 1}
    bones = {"root": _root(sections["root"])}
    bones.update((b.name, b) for b in _bones(sections["bonedata"], str(path)))
    return AsfSkeleton(bones=_set_parents(bones, sections.get("hierarchy", []), str(path)),
                       metres_per_unit=INCH / float(units.get("length", 1.0)),
                       degrees=units.get("angle", "deg").lower().startswith("deg"), source=str(path))


def read_amc(path, skeleton: AsfSkeleton) -> dict[str, np.ndarray]:
    """Each bone's dof values [F, len(dof)] (file angle units; zero where a frame omits the bone)."""
    path = Path(path)
    frames: list[dict[str, list[float]]] = []
    for line in read_text(path).splitlines():
        words = line.split()
        if not words or words[0].startswith(("#", ":")):
            continue
        if len(words) == 1 and words[0].isdigit():
            frames.append({})
        elif not frames:
            raise ValueError(f"{path}: bone values before the first frame number")
        elif words[0] not in skeleton.bones:
            raise ValueError(f"{path}: bone {words[0]!r} is not in the skeleton {skeleton.source}")
        else:
            frames[-1][words[0]] = [float(v) for v in words[1:]]
    if not frames:
        raise ValueError(f"{path} has no frames: is it an AMC file?")
    out = {}
    for name, bone in skeleton.bones.items():
        values = np.zeros((len(frames), len(bone.dof)))
        for f, frame in enumerate(frames):
            if name in frame:
                values[f, :len(frame[name])] = frame[name][:len(bone.dof)]
        out[name] = values
    return out


def _first_listed_first(angles: np.ndarray, axes: str) -> np.ndarray:
    """[F, 3, 3] rotating about axes[0] first, then axes[1], ... (angles [F, k] in radians)."""
    return euler_matrices(angles[:, ::-1], axes[::-1])


def _motion_rotation(bone: AsfBone, values: np.ndarray, to_rad: float) -> np.ndarray:
    axes = [d[1] for d in bone.dof if d.startswith("r")]
    columns = [k for k, d in enumerate(bone.dof) if d.startswith("r")]
    if not axes:
        return np.broadcast_to(np.eye(3), (len(values), 3, 3))
    return _first_listed_first(values[:, columns] * to_rad, "".join(axes))


def _root_position(bone: AsfBone, values: np.ndarray) -> np.ndarray:
    out = np.broadcast_to(bone.direction, (len(values), 3)).copy()     # rest position, replaced per dof
    for k, d in enumerate(bone.dof):
        if d in ("tx", "ty", "tz"):
            out[:, "xyz".index(d[1])] = values[:, k]
    return out


def forward_kinematics(skeleton: AsfSkeleton, motion: dict[str, np.ndarray]) -> SkeletonMotion:
    """Joints: "root", each bone's start (named after the bone), each leaf bone's end ("<bone>_end")."""
    to_rad = np.pi / 180 if skeleton.degrees else 1.0
    frames = len(motion["root"])
    ends, rotations, starts = {}, {}, {}
    for name, bone in skeleton.bones.items():
        c = _first_listed_first(bone.axis[None] * to_rad, bone.axis_order)
        local = c @ _motion_rotation(bone, motion[name], to_rad) @ np.swapaxes(c, -1, -2)
        if name == "root":
            rotations[name], ends[name] = local, _root_position(bone, motion[name])
            starts[name] = ends[name]
            continue
        rotations[name] = rotations[bone.parent] @ local
        starts[name] = ends[bone.parent]
        ends[name] = starts[name] + bone.length * rotations[name] @ bone.direction
    names = list(skeleton.bones)
    leaves = [n for n in names[1:] if not any(b.parent == n for b in skeleton.bones.values())]
    joints = names + [n + "_end" for n in leaves]
    parents = [-1] + [names.index(skeleton.bones[n].parent) for n in names[1:]] + [names.index(n) for n in leaves]
    positions = np.stack([starts[n] for n in names] + [ends[n] for n in leaves], 1)
    assert positions.shape == (frames, len(joints), 3)
    return SkeletonMotion(joints=tuple(joints), parents=tuple(parents), positions=positions, fps=CMU_FPS,
                          metres_per_unit=skeleton.metres_per_unit, source=skeleton.source)


def read_asf_amc(amc_path, asf_path=None, fps: float = CMU_FPS) -> SkeletonMotion:
    """Every joint's global position per frame (file units and axes) of an .amc or .amc.gz motion.

    The skeleton is `asf_path`, else the subject's ASF beside the motion (`02/02_01.amc.gz` -> `02/02.asf`)."""
    amc_path = Path(amc_path)
    if asf_path is None:
        asf_path = _subject_asf(amc_path)
    skeleton = read_asf(asf_path)
    result = forward_kinematics(skeleton, read_amc(amc_path, skeleton))
    result.fps, result.source = float(fps), str(amc_path)
    return result


def _subject_asf(amc_path: Path) -> Path:
    subject = amc_path.name.split("_")[0].split(".")[0]
    candidates = [amc_path.parent / f"{subject}.asf", *sorted(amc_path.parent.glob("*.asf"))]
    for candidate in candidates:
        if candidate.exists():
            return candidate
    raise FileNotFoundError(f"no ASF skeleton for {amc_path}: expected {candidates[0]} beside it; "
                            f"pass the skeleton's path")
