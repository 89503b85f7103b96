"""The synthetic data set: scenes, characters acting in them, written as sequence files.

    python -m model.data.synthetic --out DIR [--sequences K] [--seed S] [--workers 2]

writes DIR/train/*.npz and DIR/test/*.npz (format: model/data/sequence_io.py) and DIR/index.json.
Sequence i plays in scene i // per_scene; every `test_every`-th scene is a test scene, so the
split is by scene. Everything a sequence contains follows from (seed, i): files are identical
for the same seed whatever the number of workers.

Each sequence: one random body (1.5-1.95 m, varied proportions and joint placement) and walking
style, 10-20 s at 30 fps, three featured activities (cycling over the data set so every
behaviour is well represented) in a building; or, in a third of the scenes, one long walk, jog or run
through a hall, a corridor or open ground (`travel.py`); the scene cloud is kept where it can
matter, within 2.5 m of the pelvis at some frame; per frame, which joint touches which scene point, and a behaviour tag.

Defaults: 300 sequences in 300 scenes, 270 of them (19.5k windows of 90 frames at stride 5) for
training; about 2 minutes on 2 CPU cores, ~0.5 GB.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from ..contact import ContactSpec
from ..data.sequence_io import MotionSequence, save_sequence, windows_in
from .character import sample_captured_body
from .layout import generate_scene
from .locomotion import sample_gait
from .story import act, features_for
from .surfaces import near_path, nearest_point_index, sample_box_surfaces
from .timeline import TAGS
from .travel import travel, travel_scene, travel_speed

FPS = 30.0


@dataclass(frozen=True)
class SyntheticConfig:
    sequences: int = 300
    seed: int = 0
    per_scene: int = 1            # sequences per scene
    test_every: int = 10          # every 10th scene is held out
    travel_every: int = 3         # every 3rd block of test_every scenes is large spaces walked or run through
                                  # (travel.py); 0: none
    min_seconds: float = 10.0
    max_seconds: float = 20.0
    radius: float = ContactSpec.radius    # the scene is kept within this distance of the pelvis path (m)


def split_of(scene_index: int, config: SyntheticConfig) -> str:
    return "test" if scene_index % config.test_every == config.test_every - 1 else "train"


def is_travel(scene_index: int, config: SyntheticConfig) -> bool:
    """Travel scenes come in whole blocks of `test_every` scenes (every `travel_every`-th block), so the
    activity blocks keep `features_for`'s cycle whole and both splits feature every behaviour equally."""
    block = scene_index // config.test_every
    return bool(config.travel_every) and block % config.travel_every == config.travel_every - 1


def generate_motion(index: int, config: SyntheticConfig = SyntheticConfig()):
    """(scene, body, motion, rng) of sequence `index` (deterministic); `rng` continues the
    sequence's random stream (the scene points are drawn from it)."""
    scene_index = index // config.per_scene
    scene_rng = np.random.default_rng([config.seed, scene_index, 0])
    travelling = is_travel(scene_index, config)
    speed = travel_speed(scene_rng) if travelling else 0.0
    scene = (travel_scene(scene_rng, f"scene{scene_index:05d}", speed) if travelling
             else generate_scene(scene_rng, f"scene{scene_index:05d}"))
    rng = np.random.default_rng([config.seed, scene_index, 1 + index % config.per_scene])
    body = sample_captured_body(rng)
    gait = sample_gait(rng, body)
    frames = int(round(rng.uniform(config.min_seconds, config.max_seconds) * FPS))
    if travelling:
        return scene, body, travel(body, gait, scene, rng, frames, speed), rng
    return scene, body, act(body, gait, scene, rng, frames, features=features_for(index)), rng


def generate_sequence(index: int, config: SyntheticConfig = SyntheticConfig()) -> MotionSequence:
    """Sequence `index` of the data set defined by `config` (deterministic)."""
    scene, body, motion, rng = generate_motion(index, config)
    joints = motion.joints.astype(np.float32)
    # Scene points where a 2.5 m crop around the pelvis can reach them: within radius + 18 cm of
    # the pelvis path, itself rounded to a 20 cm grid (at most 17.3 cm off).
    root = motion.joints[:, 0]
    margin = config.radius + 0.3
    points = sample_box_surfaces(scene, rng, root.min(0) - margin, root.max(0) + margin)
    centres = np.unique(np.round(root / 0.2), axis=0) * 0.2
    points = points[near_path(points, centres, config.radius + 0.18)]
    # Contact ground truth as scene point indices.
    contact = -np.ones(motion.contact.shape, np.int32)
    where = motion.contact_xyz[motion.contact]
    if len(where):
        uniq, inverse = np.unique(np.round(where, 4), axis=0, return_inverse=True)
        idx = nearest_point_index(points, uniq, max_dist=0.06)
        contact[motion.contact] = idx[inverse.reshape(-1)]
    return MotionSequence(joints=joints, scene_points=points, skeleton="smplx22", fps=FPS,
                          scene_id=scene.scene_id, name=f"seq{index:05d}", contact_joint_point=contact,
                          behaviour=motion.tag.astype(np.int8), behaviour_names=TAGS,
                          solid_boxes=scene.boxes.astype(np.float32), solid_kinds=scene.kind.astype(np.int8))


def file_name(index: int, config: SyntheticConfig) -> str:
    scene_index = index // config.per_scene
    return f"{split_of(scene_index, config)}/seq{index:05d}_scene{scene_index:05d}.npz"


def _work(args):
    index, config, out = args
    seq = generate_sequence(index, config)
    name = file_name(index, config)
    save_sequence(Path(out) / name, seq)
    return {"file": name, "scene": seq.scene_id, "frames": seq.frames, "points": len(seq.scene_points),
            "behaviour_frames": np.bincount(seq.behaviour, minlength=len(TAGS)).tolist()}


def generate_dataset(out, config: SyntheticConfig = SyntheticConfig(), workers: int = 2,
                     progress: bool = True) -> dict:
    """Write the data set into `out`; returns the index (also saved as out/index.json)."""
    from tqdm import tqdm

    out = Path(out)
    for split in ("train", "test"):
        (out / split).mkdir(parents=True, exist_ok=True)
    jobs = [(i, config, str(out)) for i in range(config.sequences)]
    start = time.time()
    bar = tqdm(total=len(jobs), desc="synthetic sequences", unit="seq", disable=not progress)
    if workers > 1:
        with get_context("spawn" if os.name == "nt" else "fork").Pool(workers) as pool:
            records = []
            for r in pool.imap(_work, jobs, chunksize=1):
                records.append(r)
                bar.update()
    else:
        records = []
        for j in jobs:
            records.append(_work(j))
            bar.update()
    bar.close()
    splits = {s: [r for r in records if r["file"].startswith(s + "/")] for s in ("train", "test")}
    index = {
        "config": asdict(config), "fps": FPS, "skeleton": "smplx22", "behaviours": list(TAGS),
        "seconds": round(time.time() - start, 1),
        "splits": {s: {"sequences": len(rs), "scenes": len({r["scene"] for r in rs}),
                       "windows": sum(windows_in(r["frames"]) for r in rs)} for s, rs in splits.items()},
        "files": records,
    }
    # The generation time varies run to run; keep it out of the file so data sets stay identical.
    (out / "index.json").write_text(json.dumps({k: v for k, v in index.items() if k != "seconds"}, indent=1))
    return index


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m model.data.synthetic", description=__doc__.split("\n\n")[0])
    d = SyntheticConfig()
    p.add_argument("--out", required=True, help="output folder (train/ and test/ are created in it)")
    p.add_argument("--sequences", type=int, default=d.sequences, help=f"how many sequences (default {d.sequences})")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--per-scene", type=int, default=d.per_scene, help="sequences per scene")
    p.add_argument("--test-every", type=int, default=d.test_every, help="every N-th scene is a test scene")
    p.add_argument("--travel-every", type=int, default=d.travel_every,
                   help="every N-th block of --test-every scenes is halls, corridors or open ground walked or "
                        "run through (0: none)")
    p.add_argument("--min-seconds", type=float, default=d.min_seconds)
    p.add_argument("--max-seconds", type=float, default=d.max_seconds)
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    if (a.sequences < 1 or a.per_scene < 1 or a.test_every < 2 or a.travel_every < 0
            or not 3.0 <= a.min_seconds <= a.max_seconds):
        p.error("need --sequences >= 1, --per-scene >= 1, --test-every >= 2, --travel-every >= 0, "
                "3 <= --min-seconds <= --max-seconds")
    config = SyntheticConfig(sequences=a.sequences, seed=a.seed, per_scene=a.per_scene, test_every=a.test_every,
                             travel_every=a.travel_every, min_seconds=a.min_seconds, max_seconds=a.max_seconds)
    index = generate_dataset(a.out, config, workers=max(1, a.workers), progress=not a.quiet)
    tr, te = index["splits"]["train"], index["splits"]["test"]
    print(f"wrote {tr['sequences']} train sequences ({tr['scenes']} scenes, {tr['windows']} windows) and "
          f"{te['sequences']} test sequences ({te['scenes']} scenes, {te['windows']} windows) to {a.out} "
          f"in {index['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
