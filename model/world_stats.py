"""The statistics that show a world's habits, measured the same way on motion capture and on our synthetic world.

    python -m model.world_stats --data data/cmu --data data/cmu:walk --data data/synthetic --split train

prints one Markdown table (a column per world) and writes results/world_statistics.{md,json,png}.
Speeds are horizontal (xy) pelvis speeds in m/s, from central differences over 5 frames (t-2 to t+2);
"moving" is faster than 0.5 m/s. Frame counts are at 30 fps (they follow `fps`).

speed ratio    Windows of 90 frames (30 past + 60 future) every 5 frames. Current speed: pelvis
               displacement from frame 24 to 29 / 5 frames; future speed: pelvis path length over the
               60 future frames / 2 s. Over windows with current speed > 0.8 m/s: the median of
               future / current, the share below 0.4 (the person nearly stops), the count.
turning rate   Facing = the right-hip-to-left-hip vector turned by -90 deg in the ground plane; the rate
               of its unwrapped angle over 5 frames, |deg/s|, over moving frames: median and p90.
stops          Transitions from moving (> 0.5 m/s for at least 0.5 s) to still (< 0.15 m/s for at least
               0.3 s), per minute of moving time.
pelvis bob     Pelvis height minus its centred 1 s moving average, over frames at 0.5-2.5 m/s; the
               peak-to-peak amplitude as 2*sqrt(2)*std (exact for a sinusoid), in mm.
step length    A foot is planted while its ankle is within 5 cm of its lowest height within +-1 s and moves
               horizontally slower than half the pelvis speed; a strike starts a plant (plants of one
               foot under 0.25 s apart are one; one starting in a sequence's first 0.25 s may have begun
               before it, and is left out). A step: consecutive strikes of opposite feet; its length is
               the distance between the two plants along the pelvis's travel between the strikes (so
               stance width does not count), its speed the mean pelvis speed between them. Median
               length per speed bin (0.5-1, 1-1.5, 1.5-2, 2-3, 3-4 m/s).
bodies         A sequence's body: its 21 median bone lengths (joint to parent); sequences agreeing within
               1 mm on every bone are one body, so clips of one subject count once (a bone whose length
               wobbles within a clip, as joints placed along a bending spine do, is given 1 mm + twice
               its frame-to-frame std). Per bone the coefficient of variation across bodies (population
               std / mean, %), NaN under 2 bodies.
proportions    Per body: hip width (hip to hip) / leg length (hip-knee + knee-ankle, mean of sides);
               standing pelvis height (90th percentile of pelvis height above the frame's lower ankle) /
               leg length; arm length (shoulder-elbow + elbow-wrist, mean of sides) / stature proxy
               (95th percentile of head height above the lower ankle). Median, min, max and the
               spread max/min - 1 (%) across bodies.
Statistics with nothing to measure are NaN (counts 0); sequences shorter than a window have no windows.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from .data.sequence_io import MotionSequence, load_split
from .skeleton import SMPLX22, bone_lengths

PAST_S, FUTURE_S, WINDOW_EVERY_S = 1.0, 2.0, 1 / 6   # windows: 30 + 60 frames, one every 5 frames
CURRENT_S = 1 / 6                 # current speed: displacement over the last 5 observed frames
RATIO_MIN_SPEED, RATIO_LOW = 0.8, 0.4
MOVING, STILL = 0.5, 0.15         # m/s
MOVING_FOR_S, STILL_FOR_S = 0.5, 0.3
WALK_MAX = 2.5                    # m/s: the pelvis bob is measured between MOVING and this
FLOOR_S, PLANT_HEIGHT = 1.0, 0.05  # a plant: within 5 cm of the ankle's lowest height within +-1 s
PLANT_SPEED_SHARE = 0.5           # ... and horizontally slower than this share of the pelvis speed
SAME_PLANT_S = 0.25
SPEED_BINS = ((0.5, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 3.0), (3.0, 4.0))
SAME_BODY_M = 1e-3
PROPORTIONS = ("hip_width_over_leg", "pelvis_height_over_leg", "arm_over_height")

_J = SMPLX22.index
PELVIS, HEAD = _J("pelvis"), _J("head")
HIPS, ANKLES = (_J("left_hip"), _J("right_hip")), (_J("left_ankle"), _J("right_ankle"))
BONE_OF = {child: i for i, (_, child) in enumerate(SMPLX22.bones)}   # joint -> index of its bone to the parent
BONE_NAMES = tuple(f"{SMPLX22.joints[p]}-{SMPLX22.joints[c]}" for p, c in SMPLX22.bones)


def _quantile(values, q: float) -> float:
    v = np.asarray(values, float).reshape(-1)
    v = v[np.isfinite(v)]
    return float(np.quantile(v, q)) if len(v) else float("nan")


def _central_rate(x: np.ndarray, fps: float, half: int = 2) -> np.ndarray:
    """[F, ...] -> [F, ...]: (x[t+half] - x[t-half]) / (2 half / fps); NaN where that leaves the sequence."""
    out = np.full(x.shape, np.nan)
    if len(x) > 2 * half:
        out[half:-half] = (x[2 * half:] - x[:-2 * half]) * fps / (2 * half)
    return out


def _horizontal_speed(xy: np.ndarray, fps: float, half: int = 2) -> np.ndarray:
    """xy [F, 2] metres -> [F] m/s, NaN at the first and last `half` frames."""
    return np.linalg.norm(_central_rate(xy, fps, half), axis=-1)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of every run of True in a [F] mask."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(mask, np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _frames(seconds: float, fps: float) -> int:
    return max(1, round(seconds * fps))


def _speed_ratios(xy: np.ndarray, fps: float) -> list[float]:
    """Future / current pelvis speed of every window whose current speed > 0.8 m/s (module docstring)."""
    past, future, every, cur = (_frames(s, fps) for s in (PAST_S, FUTURE_S, WINDOW_EVERY_S, CURRENT_S))
    path = np.linalg.norm(np.diff(xy, axis=0), axis=-1)       # [F-1]: frame i to i+1
    ratios = []
    for start in range(0, len(xy) - past - future + 1, every):
        last = start + past - 1
        current = np.linalg.norm(xy[last] - xy[last - cur]) * fps / cur
        if current > RATIO_MIN_SPEED:
            ratios.append(float(path[last:last + future].sum() * fps / future / current))
    return ratios


def _facing(joints: np.ndarray) -> np.ndarray:
    """[F] unwrapped facing angle (radians from +x): the right-to-left hip vector turned by -90 deg."""
    h = joints[:, HIPS[0], :2] - joints[:, HIPS[1], :2]
    return np.unwrap(np.arctan2(-h[:, 0], h[:, 1]))


def _stops(speed: np.ndarray, fps: float) -> int:
    """Moves (> 0.5 m/s for 0.5 s) followed by a rest (< 0.15 m/s for 0.3 s), in a [F] speed."""
    moving = [(s, 1) for s, e in _runs(speed > MOVING) if e - s >= _frames(MOVING_FOR_S, fps)]
    still = [(s, 0) for s, e in _runs(speed < STILL) if e - s >= _frames(STILL_FOR_S, fps)]
    stops, was_moving = 0, False
    for _, is_moving in sorted(moving + still):
        stops += was_moving and not is_moving
        was_moving = bool(is_moving)
    return stops


def _bob_residuals(z: np.ndarray, speed: np.ndarray, fps: float) -> np.ndarray:
    """Pelvis height minus its centred 1 s mean, at the walking frames whose whole window is inside."""
    w = round(fps) | 1
    if len(z) < w:
        return np.zeros(0)
    h = w // 2
    residual = z[h:len(z) - h] - np.convolve(z, np.ones(w) / w, "valid")
    sp = speed[h:len(z) - h]
    return residual[(sp > MOVING) & (sp <= WALK_MAX)]


def _strikes(joints: np.ndarray, pelvis_speed: np.ndarray, fps: float) -> list[tuple[int, int, np.ndarray]]:
    """(frame, foot 0 left / 1 right, planted xy [2]) of every foot strike, in time order."""
    reach, merge = _frames(FLOOR_S, fps), _frames(SAME_PLANT_S, fps)
    strikes = []
    for foot, ankle in enumerate(ANKLES):
        z = joints[:, ankle, 2].astype(float)
        floor = np.lib.stride_tricks.sliding_window_view(np.pad(z, reach, constant_values=np.inf),
                                                         2 * reach + 1).min(-1)
        speed = _horizontal_speed(joints[:, ankle, :2], fps, half=1)
        planted = (z - floor < PLANT_HEIGHT) & (speed < PLANT_SPEED_SHARE * pelvis_speed)
        plants: list[list[int]] = []
        for s, e in _runs(planted):
            if plants and s - plants[-1][1] < merge:
                plants[-1][1] = e
            else:
                plants.append([s, e])
        strikes += [(s, foot, np.median(joints[s:e, ankle, :2], axis=0)) for s, e in plants if s >= merge]
    return sorted(strikes, key=lambda st: st[0])


def _steps(joints: np.ndarray, pelvis_speed: np.ndarray, fps: float) -> list[list[float]]:
    """[[mean pelvis speed m/s, step length m], ...] of the steps between consecutive opposite strikes."""
    pelvis, steps = joints[:, PELVIS, :2].astype(float), []
    strikes = _strikes(joints, pelvis_speed, fps)
    for (t1, f1, p1), (t2, f2, p2) in zip(strikes, strikes[1:]):
        travel = pelvis[t2] - pelvis[t1]
        if f1 == f2 or np.linalg.norm(travel) < 1e-6:
            continue
        speed = np.nanmean(pelvis_speed[t1:t2 + 1])
        if np.isfinite(speed):
            steps.append([float(speed), float(np.dot(p2 - p1, travel / np.linalg.norm(travel)))])
    return steps


def _sequence_measures(seq: MotionSequence, fps: float) -> dict:
    """Everything the statistics pool, for one sequence."""
    j = seq.joints.astype(float)
    xy = j[:, PELVIS, :2]
    speed = _horizontal_speed(xy, fps)
    moving = speed > MOVING
    turn = np.degrees(np.abs(_central_rate(_facing(j), fps)))
    lower_ankle = j[:, ANKLES, 2].min(1)
    lengths = bone_lengths(j, SMPLX22)
    return {"ratios": _speed_ratios(xy, fps), "turn": turn[moving & np.isfinite(turn)],
            "moving_frames": int(moving.sum()), "stops": _stops(speed, fps),
            "bob": _bob_residuals(j[:, PELVIS, 2], speed, fps), "steps": _steps(j, speed, fps),
            "bones": np.median(lengths, axis=0), "bone_wobble": lengths.std(axis=0),
            "hip_width": float(np.median(np.linalg.norm(j[:, HIPS[0]] - j[:, HIPS[1]], axis=-1))),
            "pelvis_height": j[:, PELVIS, 2] - lower_ankle, "head_height": j[:, HEAD, 2] - lower_ankle}


def _bodies(measures: list[dict]) -> list[list[dict]]:
    """The sequences' measures grouped by body: every bone length within 1 mm (plus twice the larger
    frame-to-frame wobble of that bone) of the group's first sequence."""
    bodies: list[list[dict]] = []
    for m in measures:
        for body in bodies:
            first = body[0]
            tolerance = SAME_BODY_M + 2 * np.maximum(first["bone_wobble"], m["bone_wobble"])
            if (np.abs(first["bones"] - m["bones"]) <= tolerance).all():
                body.append(m)
                break
        else:
            bodies.append([m])
    return bodies


def _proportions(body: list[dict]) -> dict[str, float]:
    bones = np.median([m["bones"] for m in body], axis=0)

    def limb(*ends: str) -> float:
        """Sum of the bones ending at these joints, mean of the two sides (metres)."""
        return float(np.mean([sum(bones[BONE_OF[_J(f"{side}_{e}")]] for e in ends) for side in ("left", "right")]))

    leg, arm = limb("knee", "ankle"), limb("elbow", "wrist")
    pelvis = _quantile(np.concatenate([m["pelvis_height"] for m in body]), 0.90)
    stature = _quantile(np.concatenate([m["head_height"] for m in body]), 0.95)
    return {"hip_width_over_leg": float(np.median([m["hip_width"] for m in body]) / leg),
            "pelvis_height_over_leg": pelvis / leg, "arm_over_height": float(arm / stature)}


def _spread(values: list[float]) -> dict[str, float]:
    v = np.asarray(values, float)
    if not len(v):
        return {"median": float("nan"), "min": float("nan"), "max": float("nan"), "spread_pct": float("nan")}
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()),
            "spread_pct": float((v.max() / v.min() - 1) * 100)}


def world_statistics(sequences: list[MotionSequence], fps: float = 30.0) -> dict:
    """The statistics of the module docstring over smplx22 sequences at `fps`; a JSON-serialisable dict
    (NaN where there is nothing to measure)."""
    for seq in sequences:
        if seq.skeleton != SMPLX22.name:
            raise ValueError(f"sequence {seq.name!r} has the {seq.skeleton} skeleton; world statistics need "
                             f"{SMPLX22.name} joints (pelvis, hips, ankles, head)")
        if abs(seq.fps - fps) > 1e-6:
            raise ValueError(f"sequence {seq.name!r} is at {seq.fps} fps, not {fps}: resample it or pass fps")
    measures = [_sequence_measures(s, fps) for s in sequences]
    ratios = [r for m in measures for r in m["ratios"]]
    turn = np.concatenate([m["turn"] for m in measures]) if measures else np.zeros(0)
    moving_minutes = sum(m["moving_frames"] for m in measures) / fps / 60
    stops = sum(m["stops"] for m in measures)
    bob = np.concatenate([m["bob"] for m in measures]) if measures else np.zeros(0)
    steps = [s for m in measures for s in m["steps"]]
    bins = []
    for lo, hi in SPEED_BINS:
        lengths = [length for speed, length in steps if lo <= speed < hi]
        if lengths:
            bins.append({"speed": (lo + hi) / 2, "speed_range": [lo, hi], "steps": len(lengths),
                         "step_length_m": float(np.median(lengths))})
    bodies = _bodies(measures)
    body_bones = np.array([np.median([m["bones"] for m in b], axis=0) for b in bodies]).reshape(-1, len(BONE_NAMES))
    cv = (body_bones.std(0) / body_bones.mean(0) * 100 if len(bodies) >= 2
          else np.full(len(BONE_NAMES), np.nan))
    proportions = [_proportions(b) for b in bodies]
    return {
        "sequences": len(sequences), "frames": int(sum(s.frames for s in sequences)),
        "speed_ratio_windows": len(ratios), "speed_ratio_median": _quantile(ratios, 0.5),
        "speed_ratio_below_0_4": float(np.mean(np.asarray(ratios) < RATIO_LOW)) if ratios else float("nan"),
        "speed_ratios": [round(r, 4) for r in ratios],
        "turn_rate_median_deg_s": _quantile(turn, 0.5), "turn_rate_p90_deg_s": _quantile(turn, 0.9),
        "moving_minutes": float(moving_minutes), "stops": int(stops),
        "stops_per_moving_minute": stops / moving_minutes if moving_minutes > 0 else float("nan"),
        "pelvis_bob_mm": float(2 * np.sqrt(2) * bob.std() * 1000) if len(bob) else float("nan"),
        "step_speed_bins": bins, "steps": [[round(s, 4), round(length, 4)] for s, length in steps],
        "bodies": len(bodies),
        "bone_length_cv_pct": {n: float(c) for n, c in zip(BONE_NAMES, cv)},
        "bone_length_cv_pct_median": _quantile(cv, 0.5), "bone_length_cv_pct_max": _quantile(cv, 1.0),
        **{k: _spread([p[k] for p in proportions]) for k in PROPORTIONS},
    }


def _num(x, digits: int) -> str:
    return f"{x:.{digits}f}" if x is not None and np.isfinite(x) else "–"


def _step_cell(stats: dict, lo: float, hi: float) -> str:
    for b in stats["step_speed_bins"]:
        if b["speed_range"] == [lo, hi]:
            return f"{b['step_length_m']:.2f} (n={b['steps']})"
    return "–"


def markdown_table(by_world: dict[str, dict]) -> str:
    """One Markdown table: a row per statistic, a column per world ({name: world_statistics(...)})."""
    ratio_label = f"{RATIO_MIN_SPEED:g} m/s"
    rows = [
        ("sequences", lambda s: str(s["sequences"])),
        ("moving time (min)", lambda s: _num(s["moving_minutes"], 1)),
        (f"windows > {ratio_label}", lambda s: str(s["speed_ratio_windows"])),
        (f"speed ratio, median (windows > {ratio_label})", lambda s: _num(s["speed_ratio_median"], 2)),
        (f"share of windows below {RATIO_LOW:g}×", lambda s: _num(s["speed_ratio_below_0_4"], 3)),
        ("turning rate median / p90 (deg/s)",
         lambda s: f"{_num(s['turn_rate_median_deg_s'], 0)} / {_num(s['turn_rate_p90_deg_s'], 0)}"),
        ("stops per moving minute", lambda s: _num(s["stops_per_moving_minute"], 2)),
        ("pelvis bob (mm, peak to peak)", lambda s: _num(s["pelvis_bob_mm"], 1)),
    ]
    for lo, hi in SPEED_BINS:
        if any(_step_cell(s, lo, hi) != "–" for s in by_world.values()):
            rows.append((f"step length at {lo:.1f}–{hi:.1f} m/s (m)", lambda s, lo=lo, hi=hi: _step_cell(s, lo, hi)))
    rows += [
        ("bodies", lambda s: str(s["bodies"])),
        ("bone-length spread across bodies (CV %, median / max)",
         lambda s: f"{_num(s['bone_length_cv_pct_median'], 1)} / {_num(s['bone_length_cv_pct_max'], 1)}"),
    ]
    for key, label in zip(PROPORTIONS, ("hip width / leg length", "pelvis height / leg length",
                                        "arm length / height")):
        rows.append((f"{label} (median, spread %)",
                     lambda s, key=key: f"{_num(s[key]['median'], 3)}, {_num(s[key]['spread_pct'], 1)} %"))
    lines = ["| statistic | " + " | ".join(by_world) + " |", "|---|" + "---:|" * len(by_world)]
    lines += [f"| {label} | " + " | ".join(cell(s) for s in by_world.values()) + " |" for label, cell in rows]
    return "\n".join(lines) + "\n"


def plot(by_world: dict[str, dict], path) -> None:
    """One PNG: the speed-ratio histogram, step length against speed, the proportions' spread, per world."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(16, 4.8))
    FigureCanvasAgg(fig)
    hist, scatter, bars = fig.subplots(1, 3)
    width = 0.8 / max(1, len(by_world))
    for i, (name, s) in enumerate(by_world.items()):
        ratios = np.clip(np.asarray(s["speed_ratios"], float), 0, 2)
        if len(ratios):
            hist.hist(ratios, bins=np.linspace(0, 2, 41), density=True, histtype="step", lw=1.5,
                      label=f"{name} ({len(ratios)} windows)")
        steps = np.asarray(s["steps"], float).reshape(-1, 2)
        scatter.scatter(steps[:, 0], steps[:, 1], s=5, alpha=0.4, label=f"{name} ({len(steps)} steps)")
        bars.bar(np.arange(len(PROPORTIONS)) + i * width, [s[k]["spread_pct"] for k in PROPORTIONS], width,
                 label=f"{name} ({s['bodies']} bodies)")
    hist.axvline(RATIO_LOW, color="grey", ls=":")
    hist.set(title=f"future / current speed (windows > {RATIO_MIN_SPEED:g} m/s; > 2 in the last bin)",
             xlabel="speed ratio", ylabel="density")
    scatter.set(title="step length against speed", xlabel="pelvis speed (m/s)", ylabel="step length (m)",
                xlim=(0, SPEED_BINS[-1][1]))
    bars.set_xticks(np.arange(len(PROPORTIONS)) + width * (len(by_world) - 1) / 2,
                    ["hip width / leg", "pelvis height / leg", "arm / height"])
    bars.set(title="proportions across bodies", ylabel="spread max/min - 1 (%)")
    for ax in (hist, scatter, bars):
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m model.world_stats", description=__doc__.split("\n")[0])
    ap.add_argument("--data", action="append", required=True, metavar="DIR[:TYPE]",
                    help="a folder with <split>/*.npz, optionally only its sequences of one motion type "
                         "(e.g. data/cmu:walk); repeat it for one column per world")
    ap.add_argument("--split", default="train", choices=["train", "val", "test"], help="which split (default train)")
    ap.add_argument("--out", default="results", help="folder for world_statistics.{md,json,png}")
    args = ap.parse_args(argv)
    by_world = {}
    for spec in args.data:
        folder, _, kind = spec.partition(":")
        sequences = load_split(folder, args.split)
        if kind:      # the sequences of one motion type (a real clip's, or a generator behaviour at frame 0)
            sequences = [s for s in sequences if s.behaviour is not None and s.behaviour_names[s.behaviour[0]] == kind]
            if not sequences:
                ap.error(f"--data {spec}: no sequence of type {kind!r} in {Path(folder) / args.split}")
        name = Path(folder).resolve().name + (f" {kind}" if kind else "")
        if name in by_world:
            name = f"{name} ({spec})"
        by_world[name] = world_statistics(sequences)
    table = markdown_table(by_world)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "world_statistics.md").write_text(f"World statistics, split {args.split}\n\n{table}")
    (out / "world_statistics.json").write_text(json.dumps({"split": args.split, "worlds": by_world}, indent=1))
    plot(by_world, out / "world_statistics.png")
    print(f"wrote {out / 'world_statistics.md'}, .json, .png")


if __name__ == "__main__":
    main()
