"""Stage 2's training items, computed once per run (docs/method.md §6).

Stage 2 reads, per window, the joints and the future contact points: the true ones (the nearest
sampled scene point, flagged within the contact distance) and, for the mixed-contact recipe, stage
1's (the argmax of its predicted maps). It never reads the scene points themselves. Finding those
contact points costs several times the motion network's own step (a nearest-point search over
every future frame, joint and point; a stage-1 forward pass), so they are computed once over an
unaugmented `WindowDataset`, kept in memory (float16: millimetre steps, far below the contact
error) and in a cache file, and each epoch only turns and shifts them with the window's joints.

Item (torch float32, window frame turned by a random yaw and shifted, as `WindowDataset`'s):
    joints    [P+T, J, 3]
    contacts  [T, J, 4]   the true contact points, or for a `mix` fraction of the items
                          stage 1's (absent when built with use_contact=False)
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from ..contact import ContactSpec, contact_maps, contact_points, nearest_contact_points
from ..skeleton import to_model_pose
from .augment import Augment
from .windows import WindowDataset, random_turn

_CACHE_VERSION = 1


class MotionWindows(torch.utils.data.Dataset):
    def __init__(self, windows: WindowDataset, use_contact: bool = True, stage1: torch.nn.Module | None = None,
                 stage1_id: str = "", mix: float = 0.0, contact: ContactSpec = ContactSpec(),
                 translation: float = 0.5, seed: int = 0, batch_size: int = 32, cache: Path | None = None,
                 device: torch.device | str = "cpu", log=print, augment: Augment | None = None):
        """windows: an unaugmented (train=False) WindowDataset, whose point samples fix the contact
        points. stage1: the contact network for the mix (None: true contact points only); stage1_id
        names its weights in the cache key. mix: the fraction of items given stage 1's points. contact: the
        constants the contact points are found with (stage 1's, when there is one).
        cache: a file to read the contact points from when it was built from the same windows and
        weights, and to write them to otherwise. augment: the body changes each item draws (`augment.py`)."""
        if windows.train:
            raise ValueError("MotionWindows needs an unaugmented WindowDataset (train=False); "
                             "it turns the items itself")
        if stage1 is None and mix > 0 and use_contact:
            raise ValueError("a mix of stage-1 contact points needs the stage-1 network")
        self.windows, self.skeleton = windows, windows.skeleton
        self.past, self.future = windows.past, windows.future
        self.use_contact, self.mix = use_contact, float(mix)
        self.translation, self.seed, self.epoch = float(translation), seed, 0
        self.augment = augment
        self.true_contacts = self.stage1_contacts = None
        if not use_contact:
            return
        key = {"version": _CACHE_VERSION, "items": windows.items.tolist(), "sequences": windows.names,
               "num_points": windows.num_points,
               "radius": windows.radius, "seed": windows.seed, "distance": contact.contact_distance,
               "sigma": contact.sigma,
               "stage1": stage1_id if stage1 is not None else ""}
        if cache is not None and Path(cache).exists():
            saved = torch.load(cache, map_location="cpu", weights_only=False)
            if saved.get("key") == key:
                self.true_contacts, self.stage1_contacts = saved["true"], saved["stage1"]
                log(f"contact points of {len(windows)} windows read from {cache}")
                return
        self.true_contacts, self.stage1_contacts = self._compute(stage1, contact, batch_size,
                                                                 torch.device(device), log)
        if cache is not None:
            tmp = Path(f"{cache}.{os.getpid()}.tmp")
            torch.save({"key": key, "true": self.true_contacts, "stage1": self.stage1_contacts}, tmp)
            os.replace(tmp, cache)

    @torch.no_grad()
    def _compute(self, stage1, contact: ContactSpec, batch_size, device, log):
        w, p = self.windows, self.past
        n = len(w)
        shape = (n, self.future, self.skeleton.num_joints, 4)
        true = torch.empty(shape, dtype=torch.float16)
        pred = torch.empty(shape, dtype=torch.float16) if stage1 is not None else None
        if stage1 is not None:
            stage1 = stage1.to(device).eval()
        for s in range(0, n, batch_size):
            items = [w[k] for k in range(s, min(s + batch_size, n))]
            joints = torch.stack([it["joints"] for it in items]).to(device)
            points = torch.stack([it["points"] for it in items]).to(device)
            found = nearest_contact_points(joints[:, p:], points, contact.contact_distance)
            true[s:s + len(items)] = found.half().cpu()
            if stage1 is not None:
                maps = stage1(to_model_pose(joints[:, :p], self.skeleton.root), points,
                              contact_maps(joints[:, :p], points, contact.sigma), future_only=True)
                pred[s:s + len(items)] = contact_points(maps.float(), points, contact.eps).half().cpu()
            if (s // batch_size) % 100 == 99:
                log(f"contact points: {s + len(items)}/{n} windows")
        return true, pred

    def set_epoch(self, epoch: int) -> None:
        """New turns, shifts and mix picks (reproducibly) for this epoch."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, k: int) -> dict:
        rng = np.random.default_rng([self.seed, self.epoch, int(k)])
        joints, origin = self.windows.window_joints(k)
        joints = joints - origin
        change = self.augment.draw(rng, self.skeleton) if self.augment is not None else None
        if change is not None:
            joints = change.joints(joints, self.skeleton)
        _, shift, rot = random_turn(rng, self.translation)
        item = {"joints": torch.from_numpy((joints @ rot.T + shift).astype(np.float32))}
        if self.use_contact:
            source = self.stage1_contacts if self.mix and rng.random() < self.mix else self.true_contacts
            c = source[k].double().numpy()
            if change is not None:
                c = change.contacts(c, self.skeleton)
            flag = c[..., 3:] > 0.5
            xyz = np.where(flag, c[..., :3] @ rot.T + shift, 0.0)
            item["contacts"] = torch.from_numpy(np.concatenate([xyz, flag], -1).astype(np.float32))
        return item
