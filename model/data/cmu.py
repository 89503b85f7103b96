"""The CMU motion-capture clips as a real data set: the committed split, its hashes, its sequence files.

The clips themselves are not in the repository (docs/motion_capture.md: free to use, not to be
redistributed as data); `model/data/splits/cmu.json` names every clip we use with its file, its
SHA-256, its motion type, its capture rate and its split, so that anyone holding the same files gets
the same data set:

    python -m model.data.cmu convert --root CMU --out data/cmu     # data/cmu/{train,val,test}/*.npz
    python -m model.data.cmu convert --root CMU --out data/cmu --fitted 4   # train clips in 4 fitted scenes each
    python -m model.data.cmu check --root CMU                      # every file against its hash
    python -m model.data.cmu split --root CMU                      # rewrite the split file (the rule below)

The rule (`assign_split`): subject 01 (the playground) by trial, 01-10 train, 11-12 validation, 13-14
test; every other subject whole to one side, partners recorded together (60 and 61, salsa) on the same
side, so that no person is in two splits and each split holds walking, playground and dance.
Sequence files are those of `sequence_io` on a floor patch, with the clip's motion type as the
behaviour of every frame (`TYPES`), so the evaluation's per-behaviour tables are per motion type.
With `--fitted K` every training clip is written instead as K scenes fitted around its motion
(`model/world/fitted_room.py`: supports under its feet, seat and hands, a room and furniture around it,
contact labels), `<clip>_s<k>.npz` with the clip as scene_id, cut into pieces `<clip>_s<k>p<j>` where a
stance foot finds no fitted surface (a rest that contradicts another); validation and test keep the floor patch,
so evaluation stays on the motion as captured and comparable with and without fitted training scenes.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

from .mocap import load_mocap
from .sequence_io import MotionSequence, file_digest, save_sequence, windows_in

SPLIT_FILE = Path(__file__).with_name("splits") / "cmu.json"
SPLITS = ("train", "val", "test")
TYPES = ("walk", "run", "jump", "climb/playground", "dance", "other")   # the motion types of the collection index
PLAYGROUND_SUBJECT = "01"
PLAYGROUND_TRIALS = {"train": range(1, 11), "val": range(11, 13), "test": range(13, 15)}
SUBJECT_SPLIT = {
    "train": ("03", "07", "09", "13", "14", "35", "60", "61"),
    "val": ("08", "11", "12", "16", "49"),
    "test": ("02", "05", "06", "10", "55", "131"),
}
# The salsa BVH files (60, 61) were scaled uniformly by their converter to about 0.77 of life size:
# leg (hip to ankle) 0.64 m and head joint 1.10 m above the floor, where every other CMU adult here
# has 0.80-0.87 m and 1.30-1.55 m. This brings their legs to the median leg of the other subjects.
SCALES = {"60": 1.30, "61": 1.30}
ATTRIBUTION = ("The data used in this project was obtained from mocap.cs.cmu.edu. "
               "The database was created with funding from NSF EIA-0196217.")


def assign_split(subject: str, trial: int) -> str | None:
    """The split of a clip by the rule of the module docstring; None for a subject the rule leaves out."""
    if subject == PLAYGROUND_SUBJECT:
        return next((s for s, trials in PLAYGROUND_TRIALS.items() if trial in trials), None)
    return next((s for s, subjects in SUBJECT_SPLIT.items() if subject in subjects), None)


def read_index(root) -> list[dict]:
    """The clip table of the collection index (the INDEX file in its folder): subject, trial, type, format, fps."""
    rows = []
    for line in (Path(root) / "INDEX.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 7 or not re.fullmatch(r"\d+", cells[0]) or not re.fullmatch(r"\d+", cells[1]):
            continue
        rows.append({"subject": cells[0], "trial": cells[1], "description": cells[2], "type": cells[3],
                     "format": cells[4].lower(), "fps": float(cells[6])})
    if not rows:
        raise ValueError(f"{Path(root) / 'INDEX.md'} has no clip table")
    return rows


def make_split(root) -> dict:
    """The split document for the clips in `root`, with every file's SHA-256 (what `split` writes)."""
    root = Path(root)
    clips = {}
    for row in read_index(root):
        split = assign_split(row["subject"], int(row["trial"]))
        if split is None:
            raise ValueError(f"subject {row['subject']} has no split in the rule; add it to SUBJECT_SPLIT")
        if row["type"] not in TYPES:
            raise ValueError(f"clip {row['subject']}_{row['trial']}: unknown motion type {row['type']!r}")
        clip = f"{row['subject']}_{row['trial']}"
        entry = {"split": split, "type": row["type"], "description": row["description"],
                 "file": f"{row['subject']}/{clip}.{row['format']}.gz", "fps": row["fps"]}
        if row["format"] == "amc":
            entry["skeleton"] = f"{row['subject']}/{row['subject']}.asf"
        if row["subject"] in SCALES:
            entry["scale"] = SCALES[row["subject"]]
        entry["sha256"] = file_digest(root / entry["file"])
        if "skeleton" in entry:
            entry["skeleton_sha256"] = file_digest(root / entry["skeleton"])
        clips[clip] = entry
    return {"dataset": "CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu)", "attribution": ATTRIBUTION,
            "rule": "subject 01 by trial (01-10 train, 11-12 val, 13-14 test); every other subject whole to "
                    "one side; partners 60 and 61 together", "clips": clips}


def read_split(path=SPLIT_FILE) -> dict:
    doc = json.loads(Path(path).read_text())
    bad = {c: e["split"] for c, e in doc["clips"].items() if e.get("split") not in SPLITS}
    if bad:
        raise ValueError(f"{path}: clips with an unknown split: {bad}")
    return doc


def clips_of(doc: dict, split: str) -> dict[str, dict]:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, not {split!r}")
    return {c: e for c, e in doc["clips"].items() if e["split"] == split}


def check_files(root, doc: dict) -> list[str]:
    """One line per clip whose files are missing or differ from the split's hashes (none: all match)."""
    root, problems = Path(root), []
    for clip, e in doc["clips"].items():
        for key in ("file", "skeleton"):
            if key not in e:
                continue
            path = root / e[key]
            if not path.exists():
                problems.append(f"{clip}: {path} is missing")
            elif file_digest(path) != e["sha256" if key == "file" else "skeleton_sha256"]:
                problems.append(f"{clip}: {path} differs from the split's SHA-256")
    return problems


def load_clip(root, clip: str, entry: dict) -> MotionSequence:
    """One clip as a 30 fps sequence on a floor, its motion type as the behaviour of every frame."""
    root = Path(root)
    seq = load_mocap(root / entry["file"], asf=root / entry["skeleton"] if "skeleton" in entry else None,
                     fps=entry["fps"], scale=entry.get("scale", 1.0))
    seq.behaviour = np.full(seq.frames, TYPES.index(entry["type"]), np.int8)
    seq.behaviour_names = TYPES
    seq.scene_id, seq.name = clip, clip
    return seq


def load_split(root, split: str, doc: dict | None = None) -> list[MotionSequence]:
    """Every clip of a split, read from the original files in `root` (sorted by clip id)."""
    doc = doc or read_split()
    return [load_clip(root, c, e) for c, e in sorted(clips_of(doc, split).items())]


def split_table(frames: dict[str, dict[str, list[int]]]) -> str:
    """Minutes and 3 s windows (one every 10 frames) per motion type and split, as Markdown;
    frames[split][type] = each clip's frame count at 30 fps."""
    head = "| type | " + " | ".join(f"{s} min | {s} windows" for s in SPLITS) + " |"
    lines = [head, "|---|" + "---:|" * (2 * len(SPLITS))]
    for kind in (*TYPES, "all"):
        cells = []
        for split in SPLITS:
            clips = [n for t, ns in frames[split].items() if kind in (t, "all") for n in ns]
            windows = sum(windows_in(n, stride=10) for n in clips)
            cells += [f"{sum(clips) / 30 / 60:.2f}", str(windows)] if clips else ["–", "–"]
        lines.append(f"| {kind} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fitted_table(counts: dict[str, dict[str, float]]) -> str:
    """Fitted training scenes per motion type as Markdown: counts[type] = minutes, clips, scenes, the
    minutes kept over all scenes (`fitted_pieces` cuts the stretches where a stance foot has no surface)
    and the fitted boxes of each role (summed over the scenes)."""
    from ..world.fitted import ROLES

    lines = ["| type | min | clips | scenes | min in scenes | cut % | " + " | ".join(ROLES) + " | unsupported rests |",
             "|---|" + "---:|" * (len(ROLES) + 6)]
    for kind, c in counts.items():
        cut = max(0.0, 100 * (1 - c["scene_minutes"] / max(c["minutes"] * c["scenes"] / max(c["clips"], 1), 1e-9)))
        lines.append(f"| {kind} | {c['minutes']:.2f} | {c['clips']} | {c['scenes']} | {c['scene_minutes']:.2f} | "
                     f"{cut:.1f} | " + " | ".join(str(c[r]) for r in ROLES) + f" | {c['unsupported']} |")
    return "\n".join(lines)


def _write_fitted(folder: Path, seq: MotionSequence, fitted: int, counts: dict) -> None:
    from ..world.fitted import ROLES
    from ..world.fitted_room import fitted_pieces

    kind = seq.behaviour_names[seq.behaviour[0]]
    c = counts.setdefault(kind, {"minutes": 0.0, "clips": 0, "scenes": 0, "scene_minutes": 0.0, "unsupported": 0}
                          | dict.fromkeys(ROLES, 0))
    c["minutes"] += seq.frames / 30 / 60
    c["clips"] += 1
    for k in range(fitted):
        pieces, fit = fitted_pieces(seq, k)
        for piece in pieces:
            save_sequence(folder / f"{piece.name}.npz", piece)
            c["scene_minutes"] += piece.frames / 30 / 60
        c["scenes"] += 1
        c["unsupported"] += fit.supports.unsupported
        for role in ROLES:
            c[role] += fit.supports.count(role)


def convert(root, out, doc: dict | None = None, log=print, fitted: int = 0) -> dict[str, int]:
    """Write every clip of every split as `<out>/<split>/<clip>.npz` and `<out>/index.json` (the clips
    and frames per split); prints the minutes and windows per motion type; returns the frames per split.
    fitted > 0: each training clip as that many fitted scenes instead, `<clip>_s<k>[p<j>].npz`."""
    doc = doc or read_split()
    problems = check_files(root, doc)
    if problems:
        raise ValueError("the CMU files do not match the split:\n  " + "\n  ".join(problems))
    per_type, counts = {}, {}
    for split in SPLITS:
        folder = Path(out) / split
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob("*.npz"):
            old.unlink()
        per_type[split] = {}
        for clip, entry in sorted(clips_of(doc, split).items()):
            seq = load_clip(root, clip, entry)
            if fitted > 0 and split == "train":
                _write_fitted(folder, seq, fitted, counts)
            else:
                save_sequence(folder / f"{clip}.npz", seq)
            per_type[split].setdefault(entry["type"], []).append(seq.frames)
    frames = {split: sum(sum(v) for v in per_type[split].values()) for split in SPLITS}
    log(f"wrote {sum(len(clips_of(doc, s)) for s in SPLITS)} clips to {out}/{{{','.join(SPLITS)}}}:\n"
        + split_table(per_type))
    if counts:
        log(f"train clips in {fitted} fitted scenes each:\n" + fitted_table(counts))
    index = {"dataset": doc["dataset"], "attribution": doc["attribution"], "frames": frames,
             "clips": {s: sorted(clips_of(doc, s)) for s in SPLITS}}
    if fitted > 0:
        index["fitted"] = {"scenes_per_clip": fitted, "split": "train", "roles": counts}
    (Path(out) / "index.json").write_text(json.dumps(index, indent=1) + "\n")
    return frames


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="The CMU clips: the committed split, its hashes, sequence files.")
    ap.add_argument("command", choices=["convert", "check", "split"])
    ap.add_argument("--root", required=True, help="the folder of the CMU clips (with INDEX.md)")
    ap.add_argument("--out", default="data/cmu", help="convert: where the sequence files go")
    ap.add_argument("--split-file", default=str(SPLIT_FILE))
    ap.add_argument("--fitted", type=int, default=0, metavar="K",
                    help="convert: write each training clip in K scenes fitted around its motion (default 0: a floor)")
    a = ap.parse_args(argv)
    if a.command == "split":
        doc = make_split(a.root)
        Path(a.split_file).parent.mkdir(parents=True, exist_ok=True)
        Path(a.split_file).write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {a.split_file}: {len(doc['clips'])} clips")
        return
    doc = read_split(a.split_file)
    if a.command == "check":
        problems = check_files(a.root, doc)
        print("\n".join(problems) or f"all {len(doc['clips'])} clips match {a.split_file}")
        sys.exit(1 if problems else 0)
    try:
        if a.fitted < 0:
            ap.error("--fitted must be 0 or more")
        convert(a.root, a.out, doc, fitted=a.fitted)
    except (ValueError, FileNotFoundError) as e:
        sys.exit(str(e))


if __name__ == "__main__":
    main()
