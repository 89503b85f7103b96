"""Train one stage: `python -m model.train --stage contact|motion --config lite|paper --data DIR --out RUN`.

One readable script that runs in one process or under `torchrun` (DDP: NCCL on CUDA, Gloo on the
CPU; DistributedSampler with set_epoch; SyncBatchNorm on CUDA), with AMP on CUDA. Stage 1 learns
the contact maps (eq. 7); stage 2 learns the motion (eq. 10-13) from ground-truth contact points,
as in the paper's stage-wise training, or (`--contacts mix`) from a mix of true and stage-1 ones.
Every epoch writes a checkpoint and the optimiser state, so `--resume` continues an interrupted run
where it stopped (a checkpoint is also written every `--save-every` steps); it refuses a run folder
started with other settings.
"""
from __future__ import annotations

import argparse
import csv
import math
import shlex
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, DistributedSampler

from .checkpoint import CheckpointMeta, load_state, read_checkpoint, read_meta, save_checkpoint
from .contact import ContactSpec, contact_maps
from .contact_net import ContactNet, ContactNetConfig, contact_loss
from .data.augment import Augment, with_time_scaled
from .data.mixing import Mixed
from .data.motion_windows import MotionWindows
from .data.sequence_io import file_digest, load_split
from .data.windows import WindowDataset
from .distributed import Distributed, convert_batchnorm
from .motion_net import MotionNet, MotionNetConfig, motion_loss, start_as_ablation
from .optim import linear_decay, make_optimizer
from .skeleton import to_model_pose


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description="Train the contact (stage 1) or motion (stage 2) network.")
    ap.add_argument("--stage", choices=["contact", "motion"], required=True)
    ap.add_argument("--config", choices=["lite", "paper"], default="lite")
    ap.add_argument("--data", required=True, action="append",
                    help="folder of sequence files (its train split is used); repeat it to train on several "
                         "together, e.g. the synthetic world and real clips (--data data/synthetic --data data/cmu)")
    ap.add_argument("--share", type=_floats, default=(), metavar="W1,W2,...",
                    help="the part of each epoch's windows every --data folder fills, in their order (e.g. "
                         "0.5,0.5; default: each folder's own number of windows)")
    ap.add_argument("--epoch-windows", type=int, default=0,
                    help="with --share: windows per epoch (default: all the folders' windows)")
    ap.add_argument("--speed-copies", type=_floats, default=(), metavar="R1,R2,...",
                    help="add each locomotion sequence played at these rates (e.g. 0.85,1.15)")
    ap.add_argument("--no-augment", action="store_true",
                    help="no body changes (mirror, scale, proportions: model/data/augment.py), the yaw turn alone")
    ap.add_argument("--out", required=True, help="run folder for checkpoints and logs")
    ap.add_argument("--no-contact", action="store_true", help="stage 2 without contacts (the ablation)")
    ap.add_argument("--contacts", choices=["gt", "mix"], default="gt",
                    help="stage 2: train on ground-truth contact points (the paper), or on a per-window "
                         "mix of ground-truth and stage-1 predicted ones (needs --contact-weights)")
    ap.add_argument("--contact-weights", help="stage 2 with --contacts mix: the stage-1 checkpoint")
    ap.add_argument("--mix-fraction", type=float, default=0.5,
                    help="stage 2 with --contacts mix: the fraction of windows given stage 1's contact points")
    ap.add_argument("--init", help="start from the weights of this checkpoint of the same stage (fine-tuning); "
                    "a w/o-contact one for a stage-2 run with contacts: it starts as that network")
    ap.add_argument("--peak-weight", type=float, default=0.0,
                    help="stage 1: weight of the per-joint peak term of the contact loss (0: eq. 7 alone)")
    ap.add_argument("--motion-distance", choices=["square", "l2"], default="square",
                    help="stage 2's loss per joint: the squared distance (the paper) or the distance itself")
    ap.add_argument("--peak-at", choices=["max", "true"], default="max",
                    help="stage 1's peak term: on the predicted map's largest value, or on its value at the true "
                         "contact point")
    ap.add_argument("--facing", action="store_true",
                    help="stage 1: read each window turned to the character's facing, as stage 2 does")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--fixed-epochs", type=float, default=0, help="epochs at full lr before the decay")
    ap.add_argument("--batch-size", type=int, default=32, help="global batch, split over processes")
    ap.add_argument("--lr", type=float, default=None, help="default: the paper's (contact 5e-4, motion 1e-3)")
    ap.add_argument("--num-points", type=int, default=5000)
    ap.add_argument("--stride", type=int, default=5)
    ap.add_argument("--max-steps", type=int, default=0,
                    help="stop after this many steps (0: all); the schedule still spans --epochs")
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resume", action="store_true", help="continue from the run folder's last checkpoint")
    ap.add_argument("--save-every", type=int, default=200, help="also checkpoint every this many steps")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--prepare-only", action="store_true",
                    help="stage 2: find the windows' contact points (cached in the run folder, so a run with the "
                         "same windows and stage-1 weights reads them) and stop: `make train` does it on every "
                         "core before the two stage-2 runs share them")
    return ap.parse_args(argv)


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of numbers") from None
    if any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: every value must be positive")
    return values


def build(args, skeleton):
    if args.stage == "contact":
        cfg = getattr(ContactNetConfig, args.config)(num_joints=skeleton.num_joints)
        cfg.canonical = args.facing
        cfg.hips = (skeleton.index("left_hip"), skeleton.index("right_hip"))
        return ContactNet(cfg), cfg
    cfg = getattr(MotionNetConfig, args.config)(num_joints=skeleton.num_joints, root=skeleton.root)
    cfg.use_contact = not args.no_contact
    cfg.hips = (skeleton.index("left_hip"), skeleton.index("right_hip"))
    return MotionNet(cfg), cfg


def run_contact_spec(args) -> ContactSpec:
    """The contact constants of this run: those of the stage-1 network it builds on (--contact-weights,
    or --init when fine-tuning stage 1), so that its maps and contact points match that network's;
    the defaults otherwise."""
    base = args.contact_weights if args.stage == "motion" and args.contacts == "mix" else None
    base = base or (args.init if args.stage == "contact" else None)
    return read_meta(base).contact if base else ContactSpec()


def stage_loss(net, batch, args, cfg, skeleton, contact: ContactSpec) -> dict:
    """One batch's losses. joints [B, P+T, J, 3], centred on the last past root; stage 1 also reads
    points [B, N, 3], stage 2 contacts [B, T, J, 4] (the items of MotionWindows)."""
    joints, p = batch["joints"], cfg.past
    pose = to_model_pose(joints[:, :p], skeleton.root)
    if args.stage == "contact":
        points = batch["points"]
        with torch.autocast(joints.device.type, enabled=False):
            target = contact_maps(joints, points, contact.sigma)                 # [B, P+T, J, N]
        pred = net(pose, points, target[:, :p])
        return {"loss": contact_loss(pred.float(), target, args.peak_weight, args.peak_at)}
    # The contact points come with the items (MotionWindows): the true ones, or with --contacts mix
    # stage 1's for a fraction of the windows, as the forecaster gives them at test time, so the
    # motion network learns how far to trust them (it is never told which it got).
    cont = batch.get("contacts") if cfg.use_contact else None
    y, root = net(pose, cont)
    return motion_loss(y.float(), root.float(), joints, cont, cfg, distance=args.motion_distance)


# What a run was started with; --resume refuses to continue a run with other values.
RECIPE = ("config", "batch_size", "epochs", "fixed_epochs", "lr", "num_points", "stride", "seed", "contacts",
          "mix_fraction", "peak_weight", "peak_at", "facing", "share", "epoch_windows", "speed_copies",
          "no_augment", "motion_distance")


def recipe(args) -> dict:
    """The recipe values as they read back from a checkpoint's JSON (lists, not tuples)."""
    return {k: list(v) if isinstance(v, tuple) else v for k in RECIPE for v in [getattr(args, k)]}


def command_line() -> str:
    """How this run was started, as one would type it in the repository (no path of this machine)."""
    return "python -m model.train " + shlex.join(sys.argv[1:])


def checkpoint_meta(args, cfg, skeleton, epoch, steps, contact: ContactSpec) -> CheckpointMeta:
    return CheckpointMeta(stage=args.stage, config=cfg.to_dict(), skeleton=skeleton.name,
                          past=cfg.past, future=cfg.future, num_points=args.num_points, **asdict(contact),
                          extra={"epoch": epoch, "steps": steps, "config_name": args.config,
                                 "data": "+".join(Path(d).name for d in args.data), "command": command_line(),
                                 "recipe": recipe(args)})


def training_items(args, d: Distributed, out: Path, contact: ContactSpec):
    """The stage's training set: the windows of the train split, and for stage 2 each window's contact
    points (true ones, or a mix with stage 1's), found once and cached in the run folder."""
    stage1, stage1_id = None, ""
    if args.stage == "motion" and args.contacts == "mix" and not args.no_contact:
        if not args.contact_weights:
            sys.exit("--contacts mix needs --contact-weights (the stage-1 checkpoint)")
        tensors, c_meta = read_checkpoint(args.contact_weights)
        stage1 = ContactNet(ContactNetConfig.from_dict(c_meta.config))
        load_state(stage1, tensors, args.contact_weights)
        stage1_id = file_digest(args.contact_weights)
    if args.epoch_windows and not args.share:
        sys.exit("--epoch-windows needs --share (the part of each epoch every --data folder fills)")
    if args.share and len(args.share) != len(args.data):
        sys.exit(f"--share gives {len(args.share)} shares for {len(args.data)} --data folders")
    folders = [with_time_scaled(load_split(folder, "train"), args.speed_copies) for folder in args.data]
    sequences = [seq for seqs in folders for seq in seqs]
    augment = None if args.no_augment else Augment()
    windows = WindowDataset(sequences, num_points=args.num_points, radius=contact.radius, stride=args.stride,
                            train=args.stage == "contact", seed=args.seed, augment=augment)
    items = windows
    if args.stage == "motion":
        items = MotionWindows(windows, use_contact=not args.no_contact, stage1=stage1, stage1_id=stage1_id,
                              mix=args.mix_fraction if stage1 is not None else 0.0, contact=contact, seed=args.seed,
                              cache=out / "motion_windows.pt" if d.main and not args.no_contact else None,
                              device=d.device, log=(lambda m: print(m, flush=True)) if d.main else (lambda *_: None),
                              augment=augment)
    if not args.share:
        return items
    folder_of = np.repeat(np.arange(len(folders)), [len(seqs) for seqs in folders])
    return Mixed(items, folder_of[windows.items[:, 0]], args.share, seed=args.seed, length=args.epoch_windows)


def resume_state(args, out: Path, name: str, net, opt, sched, per_epoch: int, main: bool) -> tuple[int, int, int]:
    """(epoch, batches done in it, steps) to continue from: a run folder's last checkpoint with --resume
    (refused when it was trained with another recipe), else the start."""
    state_path = out / f"{name}_state.pt"
    if not (args.resume and state_path.exists()):
        return 0, 0, 0
    state = torch.load(state_path, map_location="cpu", weights_only=True)
    tensors, saved = read_checkpoint(out / f"{name}.safetensors")
    before = saved.extra.get("recipe")
    if before != recipe(args):
        now = recipe(args)
        changed = ", ".join(f"--{k.replace('_', '-')} {before.get(k)!r} -> {now[k]!r}"
                            for k in RECIPE if before and before.get(k) != now[k])
        why = changed or "from before recipes were recorded"
        sys.exit(f"{out / name} was trained with other settings ({why}); "
                 "resume it with the same ones, or train into another --out")
    load_state(net, tensors, out / f"{name}.safetensors")
    opt.load_state_dict(state["optimizer"])
    sched.load_state_dict(state["scheduler"])
    start_epoch, skip, steps = int(state["epoch"]), int(state["batch"]), int(state["steps"])
    if skip >= per_epoch:
        start_epoch, skip = start_epoch + 1, 0
    if main:
        print(f"resumed {name} at epoch {start_epoch + 1}, batch {skip} ({steps} steps)")
    return start_epoch, skip, steps


def main(argv=None) -> None:
    args = parse_args(argv)
    d = Distributed()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed + d.rank)
    out = Path(args.out)
    name = args.stage if not args.no_contact else "motion_nocontact"
    if d.main:
        out.mkdir(parents=True, exist_ok=True)

    contact = run_contact_spec(args)
    dataset = training_items(args, d, out, contact)
    if args.prepare_only:
        if d.main:
            print(f"{len(dataset)} training items ready in {out}", flush=True)
        return
    skeleton = dataset.skeleton
    if args.batch_size % d.world:
        sys.exit(f"--batch-size {args.batch_size} must be divisible by the {d.world} processes")
    per_rank = args.batch_size // d.world
    # One sampler for one process or many: rank r of W takes every W-th index of the same seeded
    # permutation, so W processes see exactly the global batches that one process would.
    sampler = DistributedSampler(dataset, num_replicas=d.world, rank=d.rank, shuffle=True,
                                 seed=args.seed, drop_last=True)
    per_epoch = len(sampler) // per_rank

    net, cfg = build(args, skeleton)
    if args.init:
        tensors, init_meta = read_checkpoint(args.init)
        if init_meta.stage != args.stage:
            sys.exit(f"--init {args.init} is a {init_meta.stage} checkpoint; this run trains the {args.stage} stage")
        if args.stage == "motion" and cfg.use_contact and init_meta.config.get("use_contact") is False:
            # from the w/o-contact ablation: the network starts as it, contacts read by zero weights
            tensors = start_as_ablation(net, tensors)
        load_state(net, tensors, args.init)
    net.to(d.device)
    if d.world > 1:
        # Statistics of the global batch: torch's SyncBatchNorm on CUDA, ours on any other backend.
        net = (torch.nn.SyncBatchNorm.convert_sync_batchnorm(net) if d.device.type == "cuda"
               else convert_batchnorm(net))
    model = torch.nn.parallel.DistributedDataParallel(
        net, device_ids=[d.device] if d.device.type == "cuda" else None) if d.world > 1 else net
    opt = make_optimizer(net, args.stage, lr=args.lr)
    # The schedule belongs to the whole run (--epochs); --max-steps only stops it early, so a run
    # stopped that way and resumed follows the same learning rates as one that never stopped.
    sched = linear_decay(opt, args.epochs * per_epoch, int(args.fixed_epochs * per_epoch))
    amp = d.device.type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=amp)

    state_path = out / f"{name}_state.pt"
    start_epoch, skip, steps = resume_state(args, out, name, net, opt, sched, per_epoch, d.main)

    def save(epoch: int, batch: int) -> None:
        """Weights and optimiser state after `batch` batches of `epoch` (what --resume reads)."""
        if d.main:
            meta = checkpoint_meta(args, cfg, skeleton, epoch, steps, contact)
            save_checkpoint(out / f"{name}.safetensors", net.state_dict(), meta)
            torch.save({"optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                        "epoch": epoch, "batch": batch, "steps": steps}, state_path)

    log_path = out / f"{name}_log.csv"
    log = None
    if d.main:
        new = not (args.resume and log_path.exists())
        log = open(log_path, "w" if new else "a", newline="")
        writer = csv.writer(log)
        if new:
            writer.writerow(["epoch", "step", "lr", "loss", "seconds"])
    t_start = time.time()
    done = bool(args.max_steps) and steps >= args.max_steps
    for epoch in range(start_epoch, args.epochs):
        if done:
            break
        sampler.set_epoch(epoch)
        dataset.set_epoch(epoch)
        # The epoch's order is fixed by (seed, epoch): a resumed epoch skips the batches it has done
        # without loading them.
        first = skip if epoch == start_epoch else 0
        loader = DataLoader(dataset, batch_size=per_rank, sampler=list(sampler)[first * per_rank:],
                            drop_last=True, num_workers=args.workers)
        model.train()
        bar = None
        if d.main and not args.no_progress:
            try:
                from tqdm import tqdm
                bar = tqdm(total=per_epoch, initial=first, dynamic_ncols=True,
                           desc=f"{name} epoch {epoch + 1}/{args.epochs}")
            except ImportError:
                bar = None
        running = []
        for batch_index, batch in enumerate(loader, start=first + 1):
            batch = {k: v.to(d.device, non_blocking=True) for k, v in batch.items()
                     if isinstance(v, torch.Tensor)}
            with torch.autocast(d.device.type, dtype=torch.float16, enabled=amp):
                losses = stage_loss(model, batch, args, cfg, skeleton, contact)
            opt.zero_grad(set_to_none=True)
            scaler.scale(losses["loss"]).backward()
            scaler.step(opt)
            scaler.update()
            sched.step()
            steps += 1
            running.append(losses["loss"].item())
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{np.mean(running[-50:]):.3g}")
            if d.main and steps % 20 == 0:
                writer.writerow([epoch, steps, opt.param_groups[0]["lr"], np.mean(running[-20:]),
                                 round(time.time() - t_start, 1)])
                log.flush()
            done = bool(args.max_steps) and steps >= args.max_steps
            if done or (args.save_every and steps % args.save_every == 0):
                save(epoch, batch_index)
            if done:
                break
        if bar is not None:
            bar.close()
        if not done:
            save(epoch, per_epoch)
        if d.main:
            writer.writerow([epoch, steps, opt.param_groups[0]["lr"],
                             float(np.mean(running)) if running else math.nan,
                             round(time.time() - t_start, 1)])
            log.flush()
            print(f"{name} epoch {epoch + 1}: mean loss {np.mean(running) if running else math.nan:.4g}, "
                  f"{time.time() - t_start:.0f} s", flush=True)
    if log is not None:
        log.close()
    d.close()


if __name__ == "__main__":
    main()
