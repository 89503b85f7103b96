"""Evaluate forecasts the way the paper does, plus what the paper does not show.

`python -m model.evaluate --data DIR[:SPLITS[:STRIDE]] ... [--weights model/weights] [--out RESULTS]`
prints and writes (Markdown and JSON), for every set given (e.g. the synthetic test split and the real
CMU validation and test splits, `make evaluate`), with a bootstrap 95 % interval over clips on every
mean (model/evaluation_report.py writes the report):
- the paper's table: path and pose error (mm) at 0.5/1.0/1.5/2.0 s and the mean, for the model
  with predicted contacts, with ground-truth contacts, the "w/o contact" model, and the zero-,
  constant- and damped-constant-velocity baselines;
- the same table per behaviour (the most frequent tag among a window's future frames: the generator's
  behaviour, or a real clip's motion type), with its number of windows and clips;
- stage-1 contact quality against the generator's labels (precision, recall, F1 of the flags,
  contact-point error in mm, future contact-map MSE), against "repeat the last past contact map";
- physical plausibility of the predicted motion: stance-foot sliding and depth below the surface;
- a PNG plot of error against horizon.
"""
from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from .baselines import ConstantVelocity, DampedConstantVelocity, ZeroVelocity
from .checkpoint import WEIGHTS_DIR
from .contact import ContactSpec, contact_maps, nearest_contact_points
from .forecaster import Forecaster
from .ground import UNDERFOOT_RADIUS, UNDERFOOT_REACH, foot_indices, surface_beneath
from .metrics import at_horizons, bootstrap_intervals, path_error, pose_error


def _batches(dataset, batch_size):
    for s in range(0, len(dataset), batch_size):
        items = [dataset[i] for i in range(s, min(s + batch_size, len(dataset)))]
        yield {k: np.stack([np.asarray(it[k]) for it in items]) for k in items[0]
               if isinstance(items[0][k], (np.ndarray, torch.Tensor))}


def plausibility(joints: np.ndarray, points: np.ndarray, skeleton, fps: float, truth: np.ndarray | None = None) -> dict:
    """Stance-foot sliding and penetration of one forecast. joints, truth [T, J, 3]; points [N, 3].

    A foot joint is "in stance" at a frame when it is within 3 cm of the surface beneath it at both
    that frame and the previous one; sliding is its horizontal travel per frame (mm), on the forecast's
    own stance frames and (given the true future `truth`) on the true stance frames — where the true
    foot also moved less than 1 cm. Depth is how far a foot joint is below the surface beneath it (mm,
    0 when above); a frame is "deep" when any foot joint is more than 1 cm below.
    """
    feet = foot_indices(skeleton)

    def gaps_and_slides(x):
        flat = x.reshape(-1, 3)
        gap = x[..., 2] - surface_beneath(flat, points, UNDERFOOT_RADIUS, UNDERFOOT_REACH).reshape(x.shape[:2])
        return gap, np.linalg.norm(x[1:, :, :2] - x[:-1, :, :2], axis=-1) * 1000

    x = joints[:, feet]                                                      # [T, F, 3]
    gap, slide = gaps_and_slides(x)
    depth = np.nan_to_num(np.clip(-gap, 0, None)) * 1000
    stance = (np.abs(gap[1:]) < 0.03) & (np.abs(gap[:-1]) < 0.03)
    out = {"slide_mm_per_frame": slide[stance].tolist(), "depth_mm": depth.ravel().tolist(),
           "deep_frames": int((depth.max(axis=1) > 10).sum()), "frames": int(len(depth))}
    if truth is not None:
        true_gap, true_slide = gaps_and_slides(truth[:, feet])
        true_stance = (np.abs(true_gap[1:]) < 0.03) & (np.abs(true_gap[:-1]) < 0.03) & (true_slide < 10)
        out["true_stance_slide_mm_per_frame"] = slide[true_stance].tolist()
    return out


def summarise_plausibility(rows: list[dict]) -> dict:
    def cat(key):
        found = [r[key] for r in rows if key in r]
        return np.concatenate(found) if found else np.zeros(0)

    slide, depth, true_slide = cat("slide_mm_per_frame"), cat("depth_mm"), cat("true_stance_slide_mm_per_frame")
    frames = sum(r["frames"] for r in rows)
    return {"stance_slide_mm_per_frame_mean": float(slide.mean()) if slide.size else 0.0,
            "stance_slide_mm_per_frame_p95": float(np.percentile(slide, 95)) if slide.size else 0.0,
            "true_stance_slide_mm_per_frame_mean": float(true_slide.mean()) if true_slide.size else 0.0,
            "depth_below_surface_mm_mean": float(depth.mean()) if depth.size else 0.0,
            "depth_below_surface_mm_max": float(depth.max()) if depth.size else 0.0,
            "frames_deeper_than_1cm_pct": 100.0 * sum(r["deep_frames"] for r in rows) / frames if frames else 0.0}


def contact_quality(pred_maps, pred_points, true_maps, labels, label_xyz, eps) -> dict:
    """Stage-1 quality for a batch. pred_maps, true_maps [B, T, J, N]; pred_points [B, T, J, 4];
    labels [B, T, J] bool (the generator's), label_xyz [B, T, J, 3] (centred like the points).

    Flags are the product's rule (largest map value > eps), scored against the generator's labels
    (tp/fp/fn) and against the same rule applied to the true future maps (map_tp/map_fp/map_fn)."""
    flag = pred_maps.max(axis=-1) > eps
    true_flag = true_maps.max(axis=-1) > eps
    tp, fp, fn = float((flag & labels).sum()), float((flag & ~labels).sum()), float((~flag & labels).sum())
    both = flag & labels
    err = np.linalg.norm(pred_points[..., :3] - label_xyz, axis=-1)[both] * 1000
    return {"tp": tp, "fp": fp, "fn": fn, "point_err_mm": err.tolist(),
            "map_tp": float((flag & true_flag).sum()), "map_fp": float((flag & ~true_flag).sum()),
            "map_fn": float((~flag & true_flag).sum()),
            "mse_sum": float(((pred_maps - true_maps) ** 2).sum()), "mse_count": float(true_maps.size)}


def _f1(acc: dict) -> dict:
    def prf(tp, fp, fn):
        p, r = tp / max(tp + fp, 1.0), tp / max(tp + fn, 1.0)
        return p, r, 2 * p * r / max(p + r, 1e-12)

    p, r, f1 = prf(acc["tp"], acc["fp"], acc["fn"])
    _, _, map_f1 = prf(acc["map_tp"], acc["map_fp"], acc["map_fn"])
    return {"precision": p, "recall": r, "f1": f1, "f1_vs_true_map_flags": map_f1,
            "contact_point_error_mm": float(np.mean(acc["point_err_mm"])) if acc["point_err_mm"] else float("nan"),
            "future_map_mse": acc["mse_sum"] / max(acc["mse_count"], 1.0)}


def evaluate(dataset, methods: dict, skeleton, batch_size: int = 8, tags: tuple[str, ...] = (),
             contact: ContactSpec = ContactSpec(), past: int = 30, fps: float = 30.0,
             eps: float | None = None, progress: bool = True, clusters=None) -> dict:
    """Run every method over the dataset. methods: name -> callable(past [B,P,J,3], points [B,N,3],
    gt_contacts [B,T,J,4]) -> Forecast (batched). clusters: the clip of each window (default: each
    window its own), which the bootstrap intervals draw whole. Returns the nested results dictionary."""
    eps = contact.eps if eps is None else eps
    root = skeleton.root
    path, pose = defaultdict(list), defaultdict(list)
    window_tags, plaus = [], defaultdict(list)
    cq = {k: {"tp": 0.0, "fp": 0.0, "fn": 0.0, "map_tp": 0.0, "map_fp": 0.0, "map_fn": 0.0,
              "point_err_mm": [], "mse_sum": 0.0, "mse_count": 0.0}
          for k in ("stage1", "repeat_last_map")}
    bar = None
    if progress:
        try:
            from tqdm import tqdm
            bar = tqdm(total=len(dataset), desc="evaluate", dynamic_ncols=True)
        except ImportError:
            pass
    for batch in _batches(dataset, batch_size):
        joints, points = batch["joints"].astype(np.float32), batch["points"].astype(np.float32)
        past_j, fut = joints[:, :past], joints[:, past:]
        tj, tp = torch.from_numpy(fut), torch.from_numpy(points)
        gt_cont = nearest_contact_points(tj, tp, contact.contact_distance).numpy()
        if "behaviour" in batch:
            window_tags += [int(np.bincount(row).argmax()) for row in batch["behaviour"][:, past:]]
        true_maps = contact_maps(tj, tp, contact.sigma).numpy() if "contact_points" in batch else None
        for name, fn in methods.items():
            out = fn(past_j, points, gt_cont)
            path[name].append(path_error(out.joints, fut, root))
            pose[name].append(pose_error(out.joints, fut, root))
            for i in range(len(joints)):
                plaus[name].append(plausibility(out.joints[i], points[i], skeleton, fps, fut[i]))
            if true_maps is not None and name in ("model", "zero_velocity"):
                labels = batch["contact_points"][:, past:, :, 3] > 0.5
                q = contact_quality(out.contact_maps, out.contact_points, true_maps, labels,
                                    batch["contact_points"][:, past:, :, :3], eps)
                acc = cq["stage1" if name == "model" else "repeat_last_map"]
                for k in ("tp", "fp", "fn", "map_tp", "map_fp", "map_fn", "mse_sum", "mse_count"):
                    acc[k] += q[k]
                acc["point_err_mm"] += q["point_err_mm"]
        if bar is not None:
            bar.update(len(joints))
    if bar is not None:
        bar.close()
    windows = int(sum(len(p) for p in next(iter(path.values()))))
    clusters = np.arange(windows) if clusters is None else np.asarray(clusters)[:windows]
    res = {"windows": windows, "clips": int(len(np.unique(clusters))), "overall": {}, "per_behaviour": {},
           "contact_quality": {}, "plausibility": {}}
    wt = np.array(window_tags)

    def table(pe, qe, ids):
        return {"path": at_horizons(pe.mean(0), fps), "pose": at_horizons(qe.mean(0), fps),
                "path_ci": bootstrap_intervals(pe, ids, fps), "pose_ci": bootstrap_intervals(qe, ids, fps)}

    for name in methods:
        pe, qe = np.concatenate(path[name]), np.concatenate(pose[name])
        res["overall"][name] = table(pe, qe, clusters)
        res["plausibility"][name] = summarise_plausibility(plaus[name])
        if len(wt) == len(pe):
            for ti, tname in enumerate(tags):
                sel = wt == ti
                if sel.any():
                    rows = res["per_behaviour"].setdefault(
                        tname, {"windows": int(sel.sum()), "clips": int(len(np.unique(clusters[sel])))})
                    rows[name] = table(pe[sel], qe[sel], clusters[sel])
    for k, acc in cq.items():
        if acc["mse_count"]:
            res["contact_quality"][k] = _f1(acc)
    res["_per_frame"] = {name: {"path": np.concatenate(path[name]).mean(0).tolist(),
                                "pose": np.concatenate(pose[name]).mean(0).tolist()} for name in methods}
    return res


def methods_of(weights: Path, seed: int = 0, network_lengths: bool = False,
               without_mirror: bool = False) -> tuple[Forecaster, dict]:
    """The shipped networks (with predicted and with true contacts, the w/o-contact ablation when its
    file is there) and the three baselines, as evaluate()'s methods; network_lengths adds the model
    without keeping the past's bone lengths (`Forecaster.keep_lengths`), without_mirror the model from
    the network's forecast alone (`Forecaster.mirror`)."""
    model = Forecaster.from_files(weights / "contact_lite.safetensors", weights / "motion_lite.safetensors",
                                  device="cpu", seed=seed)
    methods = {
        "model": lambda p, s, g: model.forecast_batch(p, s),
        "model_gt_contacts": lambda p, s, g: model.forecast_batch(p, s, future_contacts=g),
    }
    nocontact = weights / "motion_nocontact_lite.safetensors"
    if nocontact.exists():
        ablation = Forecaster.from_files(None, nocontact, device="cpu", seed=seed)
        methods["model_without_contacts"] = lambda p, s, g: ablation.forecast_batch(p, s)
    if network_lengths:
        raw = Forecaster(model.contact_net, model.motion_net, model.meta, device="cpu", seed=seed, keep_lengths=False)
        methods["model_network_lengths"] = lambda p, s, g: raw.forecast_batch(p, s)
    if without_mirror:
        one_way = Forecaster(model.contact_net, model.motion_net, model.meta, device="cpu", seed=seed, mirror=False)
        methods["model_without_mirror"] = lambda p, s, g: one_way.forecast_batch(p, s)
    sk, contact = model.skeleton, model.meta.contact
    for b in (ZeroVelocity(sk, contact=contact), ConstantVelocity(sk, contact=contact),
              DampedConstantVelocity(sk, contact=contact)):
        methods[b.name] = lambda p, s, g, b=b: b.forecast_batch(p, s)
    return model, methods


def evaluate_folder(folder, split: str, model: Forecaster, methods: dict, a, stride: int) -> dict:
    """One evaluation set: the windows of `<folder>/<split>/*.npz`, one every `stride` frames."""
    from .data.sequence_io import load_split
    from .data.windows import WindowDataset
    ds = WindowDataset(load_split(folder, split), num_points=a.num_points or model.meta.num_points,
                       radius=model.meta.radius, stride=stride, train=False, seed=a.seed)
    clusters = ds.items[:, 0]
    if a.max_windows:
        ds = torch.utils.data.Subset(ds, range(min(a.max_windows, len(ds))))
    tags = getattr(ds, "dataset", ds).behaviour_names or ()
    res = evaluate(ds, methods, model.skeleton, batch_size=a.batch_size, tags=tuple(tags),
                   contact=model.meta.contact, progress=not a.no_progress, clusters=clusters)
    index = Path(folder) / "index.json"
    res["real"] = index.exists() and "attribution" in json.loads(index.read_text())   # captured clips
    return res


def main(argv=None) -> None:
    from .evaluation_report import markdown, plot
    ap = argparse.ArgumentParser(description="Evaluate the forecaster and the baselines on the test splits.")
    ap.add_argument("--data", action="append", default=[], metavar="DIR[:SPLIT,...[:STRIDE]]",
                    help="a folder of sequence files, the splits to score (default: test) and the frames "
                         "between windows (default: --stride); repeat it for several sets, e.g. "
                         "--data data/synthetic --data data/cmu:val,test:5")
    ap.add_argument("--weights", default=str(WEIGHTS_DIR), help="folder with contact_lite, motion_lite "
                    "and motion_nocontact_lite .safetensors")
    ap.add_argument("--out", default="results")
    ap.add_argument("--num-points", type=int, default=0, help="scene points per window (default: the "
                    "checkpoint's N)")
    ap.add_argument("--stride", type=int, default=15, help="frames between window starts (default of --data)")
    ap.add_argument("--max-windows", type=int, default=0, help="at most this many windows per set")
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--motion", action="append", default=[], metavar="MOTION[:CONTACT]",
                    help="also score this motion checkpoint (with this stage-1 checkpoint when it uses contacts), "
                         "named by its folder; repeat it for several")
    ap.add_argument("--network-lengths", action="store_true", help="also score the model with the network's "
                    "own bone lengths (not the past's)")
    ap.add_argument("--without-mirror", action="store_true", help="also score the model from the network's "
                    "forecast alone (not its mean with the forecast of the mirrored body)")
    a = ap.parse_args(argv)
    if not a.data:
        ap.error("give at least one --data folder")
    if a.threads:
        torch.set_num_threads(a.threads)
    model, methods = methods_of(Path(a.weights), a.seed, a.network_lengths, a.without_mirror)
    for spec in a.motion:
        motion, _, contact = spec.partition(":")
        extra = Forecaster.from_files(contact or None, motion, device="cpu", seed=a.seed)
        methods[Path(motion).parent.name or Path(motion).stem] = lambda p, s, g, f=extra: f.forecast_batch(p, s)
    sets = {}
    for spec in a.data:
        folder, _, rest = spec.partition(":")
        splits, _, stride = rest.partition(":")
        if stride and not (stride.isdigit() and int(stride) > 0):
            ap.error(f"--data {spec}: the stride after the second ':' must be a positive whole number")
        for split in (splits or "test").split(","):
            title = f"{Path(folder).name} {split}"
            print(f"evaluating {title} ...", flush=True)
            sets[title] = evaluate_folder(folder, split, model, methods, a, int(stride or a.stride))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    md = markdown(sets)
    print(md)
    (out / "evaluation.md").write_text(md)
    (out / "evaluation.json").write_text(json.dumps({"sets": sets}, indent=1))
    plot(sets, out / "error_vs_horizon.png")
    print(f"wrote {out / 'evaluation.md'}, {out / 'evaluation.json'}, {out / 'error_vs_horizon.png'}")


if __name__ == "__main__":
    main()
