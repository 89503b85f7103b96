"""The window dataset of the paper (docs/method.md §2), for synthetic, GTA-IM and PROX sequences.

Each item is a 90-frame window (P = 30 observed + T = 60 future, 30 fps) starting every `stride`
frames, with the scene cropped to a 3D ball of `radius` around the root at the last observed
frame (index P-1), `num_points` points drawn from the crop (with replacement only when the crop
has fewer), everything centred on that root. Training items are also turned by a random yaw in
[0, 2 pi) about +z and shifted by a small random translation (both about the centred origin);
test items are not. Randomness comes from a generator seeded by (seed, epoch, item), so an item
is the same on every call, in any DataLoader worker, until `set_epoch` changes the epoch.

Item (torch tensors; window frame = world minus `origin`, then rotated and shifted):
    joints          [P+T, J, 3] float32
    points          [N, 3] float32
    origin          [3] float32     world position of the root at frame P-1
    yaw             [] float32      augmentation rotation (0 at test time)
    shift           [3] float32     augmentation translation (0 at test time)
  and, when every sequence has them (the synthetic data):
    contact_points  [P+T, J, 4] float32   touched scene point (window frame) and a 0/1 flag, the
                                          layout of model.contact.contact_points
    behaviour       [P+T] int64           index into `behaviour_names`
"""
from __future__ import annotations

import numpy as np
import torch

from ..contact import ContactSpec
from ..skeleton import get_skeleton
from ..world.kinematics import rot_z
from .augment import Augment
from .sequence_io import MotionSequence


def random_turn(rng: np.random.Generator, translation: float) -> tuple[float, np.ndarray, np.ndarray]:
    """The training augmentation: a yaw in [0, 2 pi) about +z and a shift in [-translation,
    translation]^3. Returns (yaw, shift [3], rotation [3, 3]); apply as x @ rotation.T + shift."""
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    return yaw, rng.uniform(-translation, translation, 3), rot_z(yaw)


class WindowDataset(torch.utils.data.Dataset):
    def __init__(self, sequences: list[MotionSequence], past: int = 30, future: int = 60, stride: int = 5,
                 radius: float = ContactSpec.radius, num_points: int = 5000, train: bool = False,
                 translation: float = 0.5, seed: int = 0, fps: float = 30.0, augment: Augment | None = None):
        """augment: the body changes a training item draws (`augment.py`; None: none), before its turn."""
        if not sequences:
            raise ValueError("WindowDataset needs at least one sequence")
        names = {s.skeleton for s in sequences}
        if len(names) != 1:
            raise ValueError(f"sequences mix skeletons ({', '.join(sorted(names))}); use one per dataset")
        for s in sequences:
            if abs(s.fps - fps) > 1e-6:
                raise ValueError(f"sequence {s.name!r} is at {s.fps} fps; resample it to {fps} fps first")
        if past < 1 or future < 0 or stride < 1 or radius <= 0 or num_points < 1:
            raise ValueError("need past >= 1, future >= 0, stride >= 1, radius > 0, num_points >= 1")
        self.skeleton = get_skeleton(names.pop())
        self.past, self.future, self.stride = past, future, stride
        self.radius, self.num_points = float(radius), num_points
        self.train, self.translation, self.seed = train, float(translation), seed
        self.augment = augment
        self.epoch = 0
        self.with_contacts = all(s.contact_joint_point is not None for s in sequences)
        # Behaviour tags only where every sequence has them under the same names (not a synthetic and
        # a real set together: the generator's behaviours are not a clip's motion types).
        self.with_behaviour = (all(s.behaviour is not None for s in sequences)
                               and len({s.behaviour_names for s in sequences}) == 1)
        self.behaviour_names = sequences[0].behaviour_names if self.with_behaviour else None
        self.names = [s.name for s in sequences]
        length = past + future
        # Each cloud is kept sorted by x, so a crop reads one contiguous slab of it; contact
        # indices are remapped to the sorted order.
        self._joints, self._points, self._xs, self._contact, self._behaviour = [], [], [], [], []
        items = []
        for i, s in enumerate(sequences):
            order = np.argsort(s.scene_points[:, 0], kind="stable")
            pts = np.ascontiguousarray(s.scene_points[order], np.float32)
            self._joints.append(s.joints)
            self._points.append(pts)
            self._xs.append(np.ascontiguousarray(pts[:, 0]))
            if self.with_contacts:
                rank = np.empty(len(order), np.int64)
                rank[order] = np.arange(len(order))
                c = s.contact_joint_point
                self._contact.append(np.where(c >= 0, rank[np.maximum(c, 0)], -1))
            if self.with_behaviour:
                self._behaviour.append(np.asarray(s.behaviour, np.int64))
            starts = np.arange(0, s.frames - length + 1, stride)
            if len(starts) == 0:
                continue
            # Windows whose crop would hold no point at all cannot be used (nothing to sample).
            origins = s.joints[starts + past - 1, self.skeleton.root].astype(np.float64)
            has = self._any_within(i, origins)
            items.extend((i, int(t)) for t in starts[has])
        self.items = np.array(items, dtype=np.int64).reshape(-1, 2)

    def _any_within(self, i, origins):
        """[W] bool: some point of cloud i within radius of each origin. Decided from 0.25 m
        voxel centres where clear-cut, by an exact crop otherwise."""
        points = self._points[i]
        if len(points) == 0:
            return np.zeros(len(origins), bool)
        cells = np.floor(points / 0.25).astype(np.int64)
        lo = cells.min(0)
        cells -= lo
        span = cells.max(0) + 1
        flat = np.unique((cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2])
        vox = np.stack([flat // (span[1] * span[2]), (flat // span[2]) % span[1], flat % span[2]], -1) + lo
        centres = (vox + 0.5) * 0.25
        half = 0.25 * np.sqrt(3) / 2
        dmin = np.full(len(origins), np.inf)
        for c in np.array_split(centres, max(1, len(centres) // 4096)):
            dmin = np.minimum(dmin, np.sqrt(((origins[:, None] - c[None]) ** 2).sum(-1)).min(1))
        out = dmin <= self.radius - half
        for k in np.nonzero(~out & (dmin <= self.radius + half))[0]:
            out[k] = len(self._crop_index(i, origins[k])) > 0
        return out

    def _crop_index(self, i, origin):
        """Indices (into the sorted cloud i) of the points within radius of origin."""
        xs, r = self._xs[i], self.radius
        a, b = np.searchsorted(xs, origin[0] - r), np.searchsorted(xs, origin[0] + r, "right")
        slab = self._points[i][a:b]
        d = slab - origin.astype(np.float32)
        near = np.nonzero(np.einsum("ij,ij->i", d, d) <= r * r)[0]
        return near + a

    def set_epoch(self, epoch: int) -> None:
        """Draw new point subsets and augmentations (reproducibly) for this epoch."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.items)

    def window_joints(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Window k's joints [P+T, J, 3] (float64, world) and its origin [3]: the root at frame P-1."""
        i, start = (int(v) for v in self.items[k])
        joints = self._joints[i][start:start + self.past + self.future].astype(np.float64)
        return joints, joints[self.past - 1, self.skeleton.root].copy()

    def __getitem__(self, k: int) -> dict:
        i, start = (int(v) for v in self.items[k])
        rng = np.random.default_rng([self.seed, self.epoch, int(k)])
        length = self.past + self.future
        joints, origin = self.window_joints(k)
        cloud = self._points[i]
        crop = self._crop_index(i, origin)
        n = len(crop)
        if n >= self.num_points:
            pick = crop[rng.choice(n, self.num_points, replace=False)]
        else:              # all of them, topped up with repeats (docs/method.md §2)
            pick = np.concatenate([crop, crop[rng.integers(0, n, self.num_points - n)]])
            pick = pick[rng.permutation(len(pick))]
        points = cloud[pick].astype(np.float64) - origin
        joints = joints - origin
        contact = None
        if self.with_contacts:
            idx = self._contact[i][start:start + length]
            flag = idx >= 0
            contact = np.zeros(idx.shape + (4,))
            contact[flag, :3] = cloud[idx[flag]] - origin
            contact[..., 3] = flag
        yaw, shift = 0.0, np.zeros(3)
        if self.train and self.augment is not None:
            change = self.augment.draw(rng, self.skeleton)
            joints, points = change.joints(joints, self.skeleton), change.points(points)
            if contact is not None:
                contact = change.contacts(contact, self.skeleton)
        if self.train:
            yaw, shift, rot = random_turn(rng, self.translation)
            joints = joints @ rot.T + shift
            points = points @ rot.T + shift
            if contact is not None:
                flag = contact[..., 3:] > 0
                contact[..., :3] = np.where(flag, contact[..., :3] @ rot.T + shift, 0.0)
        item = {"joints": torch.from_numpy(joints.astype(np.float32)),
                "points": torch.from_numpy(points.astype(np.float32)),
                "origin": torch.from_numpy(origin.astype(np.float32)),
                "yaw": torch.tensor(yaw, dtype=torch.float32),
                "shift": torch.from_numpy(shift.astype(np.float32))}
        if contact is not None:
            item["contact_points"] = torch.from_numpy(contact.astype(np.float32))
        if self.with_behaviour:
            item["behaviour"] = torch.from_numpy(self._behaviour[i][start:start + length].copy())
        return item
