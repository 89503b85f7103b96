"""Real motion capture as `MotionSequence`s on a floor: BVH (.bvh, .bvh.gz) and ASF/AMC (.amc, .amc.gz).

    seq = load_mocap("cmu/07/07_01.bvh.gz")                  # skeleton family found from the joint names
    seq = load_mocap("cmu/02/02_01.amc.gz")                  # the subject's 02.asf beside it
    seq = load_mocap("take.bvh", correspondence="studio.json")

Steps: the file skeleton's global joint positions (`bvh`, `asf_amc`) -> the 22 SMPL-X joints
(`mocap_joints`) -> metres -> Z up -> the cgspeed T-pose frame dropped -> 30 fps -> grounded (z = 0
where the feet rest) -> a floor patch as the scene. Joints [F, 22, 3] float32, world metres, Z up.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..skeleton import SMPLX22
from .asf_amc import read_asf_amc
from .bvh import read_bvh
from .mocap_joints import CMU_UNIT, Correspondence, detect_correspondence, joint_name, read_correspondence, to_smplx22
from .sequence_io import MotionSequence
from .skeleton_motion import SkeletonMotion

FPS = 30.0
STATURE = 1.70                 # metres: the body size unit detection aims at
PLAUSIBLE_STATURE = (1.2, 2.2)  # metres: a flavour's usual unit is kept when it gives a stature in here
STATURE_PER_CHAIN = 1.14       # stature / (head-pelvis + pelvis-ankle chain), the SMPL-X template's ratio
CANDIDATE_UNITS = (1.0, 0.01, CMU_UNIT, 0.0254, 0.001)    # metres per unit: m, cm, CMU, inch, mm
JUMP_FACTOR = 2.0              # a joint faster than this x the clip's p99 joint speed in its first frames: a glitch
MIN_JUMP_SPEED = 6.0           # m/s: ...and at least this fast
TPOSE_ARM_SLOPE = 0.25         # |vertical| / length of shoulder->wrist below this on both arms: a T-pose
STILL_SPEED = 0.25             # m/s: a foot slower than this is resting
FLOOR_PERCENTILE = 10          # of the resting feet's lowest joint heights at the ground level
FLOOR_LEVEL = 0.02             # metres: resting heights are grouped in levels this far apart
FLOOR_SPREAD = 4               # levels above the ground level that still count as resting on it
FLOOR_SUPPORT = 0.5            # seconds of resting feet (both feet together) that make a level the ground
FLOOR_MARGIN = 1.0             # metres of floor around the path
FLOOR_POINTS = 4096            # about this many floor points


def read_skeleton_motion(path, asf=None) -> SkeletonMotion:
    """The file skeleton's global joint positions per frame, file units and axes."""
    path = Path(path)
    kind = path.name.lower().removesuffix(".gz").rsplit(".", 1)[-1]
    if kind == "bvh":
        return read_bvh(path)
    if kind == "amc":
        return read_asf_amc(path, asf)
    raise ValueError(f"{path}: not a motion-capture file this reads (.bvh, .bvh.gz, .amc, .amc.gz)")


def y_up_to_z_up(p: np.ndarray) -> np.ndarray:
    """(x, y, z) Y up -> (x, -z, y) Z up, right-handed; [..., 3]."""
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], -1)


def stature(motion: SkeletonMotion, correspondence: Correspondence) -> float:
    """An estimate of the body's standing height in file units, from bone lengths (pose-free)."""
    name = lambda joint: joint_name(motion, correspondence, joint)    # noqa: E731
    chain = (motion.path_length(name("head"), name("pelvis"))
             + motion.path_length(name("left_ankle"), name("pelvis")))
    return STATURE_PER_CHAIN * chain


def metres_per_unit(motion: SkeletonMotion, correspondence: Correspondence) -> float:
    """The file's unit: what the file (ASF) or the correspondence (JSON) says, else the flavour's usual
    unit when the body comes out a plausible size, else the candidate unit nearest a 1.70 m body."""
    if motion.metres_per_unit is not None:
        return motion.metres_per_unit
    if correspondence.metres_per_unit is not None:
        return float(correspondence.metres_per_unit)
    size, usual = stature(motion, correspondence), correspondence.usual_metres_per_unit
    if usual is not None and PLAUSIBLE_STATURE[0] <= size * usual <= PLAUSIBLE_STATURE[1]:
        return usual
    best = min(CANDIDATE_UNITS, key=lambda unit: abs(np.log(size * unit / STATURE)))
    if not PLAUSIBLE_STATURE[0] <= size * best <= PLAUSIBLE_STATURE[1]:
        raise ValueError(f"{motion.source}: the body is {size:.3g} units tall, no unit makes that a person; "
                         f"give the scale (metres per unit) in a correspondence file")
    return best


def is_tpose(joints: np.ndarray) -> np.ndarray:
    """[F] bool: both arms horizontal (shoulder -> elbow -> wrist), joints [F, 22, 3] Z up."""
    out = np.ones(len(joints), bool)
    for side in ("left", "right"):
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist")):
            d = joints[:, SMPLX22.index(f"{side}_{b}")] - joints[:, SMPLX22.index(f"{side}_{a}")]
            out &= np.abs(d[:, 2]) < TPOSE_ARM_SLOPE * np.linalg.norm(d, axis=-1)
    return out


def drop_tpose_frame(joints: np.ndarray, flavour_adds_one: bool) -> np.ndarray:
    """Without frame 0 when the flavour adds a T-pose there, or frame 0 is one and most others are not."""
    if len(joints) < 2:
        return joints
    tpose = is_tpose(joints)
    if flavour_adds_one or (tpose[0] and tpose[1:].mean() < 0.5):
        return joints[1:]
    return joints


def drop_leading_jumps(joints: np.ndarray, fps: float, within: float = 0.25) -> np.ndarray:
    """Without the first frames up to the last jump in the first `within` seconds: a joint faster than
    `JUMP_FACTOR` x the clip's own 99th-percentile speed after them (people do not move faster at the
    start of a take). Some cgspeed conversions start with frames at another place, and most blend from
    their T-pose into the motion over a few frames. joints [F, 22, 3] metres."""
    speed = np.linalg.norm(np.diff(joints, axis=0), axis=-1).max(axis=1) * fps       # [F-1], fastest joint
    head = int(within * fps)
    later = speed[head:]
    limit = max(MIN_JUMP_SPEED, JUMP_FACTOR * float(np.percentile(later, 99))) if len(later) else MIN_JUMP_SPEED
    jumps = np.flatnonzero(speed[:head] > limit)
    return joints[jumps[-1] + 1:] if len(jumps) else joints


def resample(joints: np.ndarray, fps: float, target: float = FPS) -> np.ndarray:
    """[F', J, 3] at `target` fps by linear interpolation in time, over the same duration."""
    if abs(fps - target) < 1e-9:
        return joints
    duration = (len(joints) - 1) / fps
    t = np.arange(int(np.floor(duration * target + 1e-9)) + 1) / target * fps      # in source frames
    lo = np.minimum(np.floor(t).astype(int), len(joints) - 1)
    hi = np.minimum(lo + 1, len(joints) - 1)
    w = (t - lo)[:, None, None]
    return (1 - w) * joints[lo] + w * joints[hi]


def floor_height(joints: np.ndarray, fps: float = FPS) -> float:
    """The height the feet rest on at ground level: each foot's lowest joint (ankle, foot) over the frames
    where it is nearly still, grouped in 2 cm levels; the lowest level that holds the feet for at least
    `FLOOR_SUPPORT` seconds (a few glitch frames below it are not the ground, a raised step or box above
    it is not either), and a low percentile of the heights from that level to 8 cm above it (heel and toe
    rest at slightly different heights). Clips without resting feet
    (a run) take a low percentile of all their foot heights. joints [F, 22, 3] metres Z up."""
    heights, resting = [], []
    for side in ("left", "right"):
        foot = joints[:, [SMPLX22.index(f"{side}_ankle"), SMPLX22.index(f"{side}_foot")]]   # [F, 2, 3]
        lowest = np.argmin(foot[..., 2], 1)
        p = foot[np.arange(len(foot)), lowest]                                               # [F, 3]
        speed = np.linalg.norm(np.gradient(p, axis=0), axis=-1) * fps if len(p) > 1 else np.zeros(len(p))
        heights.append(p[:, 2])
        resting.append(speed < STILL_SPEED)
    heights, resting = np.concatenate(heights), np.concatenate(resting)
    rest, support = heights[resting], FLOOR_SUPPORT * fps
    if len(rest) < support:
        return float(np.percentile(heights, FLOOR_PERCENTILE))
    level = np.floor(rest / FLOOR_LEVEL).astype(int)
    for v in np.unique(level):
        if (np.abs(level - v) <= 1).sum() >= support:
            # the ground: this level and the resting heights just above it (a foot at rest on the floor
            # spreads over a few centimetres between heel and toe strikes)
            ground = (level >= v - 1) & (level <= v + FLOOR_SPREAD)
            return float(np.percentile(rest[ground], FLOOR_PERCENTILE))
    return float(np.percentile(rest, FLOOR_PERCENTILE))


def floor_points(joints: np.ndarray, margin: float = FLOOR_MARGIN, count: int = FLOOR_POINTS) -> np.ndarray:
    """A regular grid [M, 3] on z = 0 over the path's xy extent plus `margin`, about `count` points."""
    lo, hi = joints[..., :2].reshape(-1, 2).min(0) - margin, joints[..., :2].reshape(-1, 2).max(0) + margin
    step = np.sqrt(np.prod(hi - lo) / count)
    xs, ys = np.arange(lo[0], hi[0] + 1e-9, step), np.arange(lo[1], hi[1] + 1e-9, step)
    grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    return np.concatenate([grid, np.zeros((len(grid), 1))], 1)


def _correspondence(motion: SkeletonMotion, correspondence) -> Correspondence:
    if correspondence is None:
        return detect_correspondence(motion)
    if isinstance(correspondence, Correspondence):
        return correspondence
    return read_correspondence(correspondence)


def clip_name(path) -> str:
    """"07_01" for .../07_01.bvh.gz."""
    name = Path(path).name
    return name.removesuffix(".gz").rsplit(".", 1)[0]


def load_mocap(path, correspondence=None, asf=None, fps: float | None = None, scale: float = 1.0) -> MotionSequence:
    """A motion-capture clip as a grounded 30 fps SMPL-X 22-joint sequence on a floor patch.

    correspondence: None (found from the joint names), a `Correspondence`, or a JSON file's path.
    asf: the skeleton of an AMC motion (default: the subject's .asf beside it).
    fps: the capture rate where the file does not say it or says it wrongly (AMC files carry none:
    120 is assumed). scale: a size correction on top of the unit, for a file a converter scaled."""
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"{path}: the frame rate must be a positive number, not {fps!r}")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"{path}: the scale must be a positive number, not {scale!r}")
    motion = read_skeleton_motion(path, asf)
    motion.fps = float(fps) if fps is not None else motion.fps
    corr = _correspondence(motion, correspondence)
    missing = corr.missing(motion.joints)
    if missing:
        raise ValueError(f"{path}: {corr.name} needs joints the file lacks: {', '.join(missing)}")
    joints = to_smplx22(motion, corr) * (metres_per_unit(motion, corr) * scale)
    joints = y_up_to_z_up(joints) if corr.up == "y" else joints
    joints = drop_leading_jumps(drop_tpose_frame(joints, corr.tpose_first_frame), motion.fps)
    joints = resample(joints, motion.fps)
    joints[..., 2] -= floor_height(joints)
    name = clip_name(path)
    return MotionSequence(joints=joints, scene_points=floor_points(joints), skeleton="smplx22", fps=FPS,
                          scene_id=name, name=name)

