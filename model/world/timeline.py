"""A sequence under construction: behaviours append segments; `finish` solves the motion.

Behaviours hand over at rest, so the pelvis track is continuous; any small offset at a boundary
and every upper-body control (lean, head, arms, hand targets) are cross-faded over the segment's
blend window (0.3-0.5 s). Then the gait oscillations are laid on (arm swing, pelvis rotation,
sway, bob, hip drop, all in phase with the actual footsteps), the pelvis is lowered where the
planted legs could not reach, the feet are solved from the plants, and the pose is solved by
FK + IK (arms steered off any solid they would enter): bones stay rigid however the controls
were blended. The contact ground truth comes from the solved feet, seats and hands.

Times are frames at 30 fps; world frame Z up, metres.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .character import ANKLE, ELBOW, FOOT, HIP, PELVIS, WRIST, Body
from .feet import FLAT, LEG_REACH, NEVER, TOE, foot_tracks, gait_phase, lower_to_limit, pelvis_height_limit, smoothstep
from .kinematics import ARM_MODES, Controls, ankle_from_toe, hip_positions, solve_pose
from .locomotion import Segment, Stance
from .scenes import CEILING, WALKABLE, Scene

TAGS = ("idle", "walk", "stairs", "sit", "step_up", "touch")
TAG = {name: i for i, name in enumerate(TAGS)}
@dataclass
class Motion:
    """A solved sequence."""
    joints: np.ndarray          # [F, 22, 3]
    controls: Controls
    foot_state: np.ndarray      # [F, 2] SWING / FLAT / TOE / HEEL
    contact_xyz: np.ndarray     # [F, 22, 3] surface point each joint touches
    contact: np.ndarray         # [F, 22] bool
    tag: np.ndarray             # [F] index into TAGS
    plants: list                # per foot, the footstep plants (frame times)


def crop(m: Motion, start: int, frames: int) -> Motion:
    """Frames [start, start + frames) of a solved motion (plant times shifted to match)."""
    sl = slice(start, start + frames)
    c = Controls.zeros(frames)
    for k, v in m.controls.arrays():
        c.set(k, v[sl])
    if m.controls.hand_override is not None:
        c.hand_override = m.controls.hand_override[sl]
        c.hand_override_weight = m.controls.hand_override_weight[sl]
    plants = [[replace(p, land=p.land - start, lift=p.lift - start if p.lift < NEVER else NEVER)
               for p in side if p.lift >= start and p.land < start + frames] for side in m.plants]
    return Motion(joints=m.joints[sl], controls=c, foot_state=m.foot_state[sl], contact_xyz=m.contact_xyz[sl],
                  contact=m.contact[sl], tag=m.tag[sl], plants=plants)


class Timeline:
    def __init__(self, body: Body, scene: Scene, start: Stance):
        self.body, self.scene = body, scene
        self.plants = [[replace(start.feet[0], land=-NEVER, lift=NEVER)],
                       [replace(start.feet[1], land=-NEVER, lift=NEVER)]]
        self.segments: list[tuple[int, Segment, int]] = []
        self.n = 0
        self.state = start

    def add(self, seg: Segment, end: Stance, blend: int = 12):
        off = self.n
        for side, t in seg.lifts.items():
            self.plants[side][-1].lift = t + off
        for p in seg.plants:
            p = replace(p, land=p.land + off, lift=p.lift + off if p.lift < NEVER else NEVER)
            self.plants[p.side].append(p)
        self.segments.append((off, seg, blend))
        self.n += seg.n
        self.state = end

    def _hand_contacts(self) -> np.ndarray:
        return np.concatenate([s.hands if s.hands is not None else np.zeros((s.n, 2), bool)
                               for _, s, _ in self.segments])

    def finish(self, frames: int | None = None) -> Motion:
        """Solve the first `frames` frames (all when None)."""
        n_all = self.n
        n = n_all if frames is None else min(frames, n_all)
        channels, amps, pelvis, yaw, targets, weights = self._blended_tracks()
        c, pelvis = self._controls(channels, amps, pelvis, yaw, targets, weights)
        state = self._fit_legs(c, pelvis)
        x = solve_pose(self.body, c)
        x = _keep_hands_out(self.body, c, x, self.scene, self._hand_contacts())
        contact, where = self._contacts(x, state)
        tag = np.concatenate([s.tag for _, s, _ in self.segments])
        keep = slice(0, n)
        c_cut = Controls.zeros(n)
        for k, v in c.arrays():
            c_cut.set(k, v[keep])
        return Motion(joints=x[keep], controls=c_cut, foot_state=state[keep], contact_xyz=where[keep],
                      contact=contact[keep], tag=tag[keep], plants=self.plants)

    def _blended_tracks(self):
        """The segments' tracks end to end, each join blended over the later segment's `blend`
        frames: (channels, amps, pelvis [n, 3], yaw [n], hand targets, hand weights)."""
        first = self.segments[0][1]
        channels = {k: np.concatenate([s.channels[k] for _, s, _ in self.segments]) for k in first.channels
                    if not k.startswith(("target:", "weight:"))}
        amps = {k: np.concatenate([s.amps[k] for _, s, _ in self.segments]) for k in first.amps}
        pelvis = np.concatenate([s.pelvis for _, s, _ in self.segments])
        yaw = np.concatenate([s.yaw for _, s, _ in self.segments])
        targets = {m: np.concatenate([s.channels.get("target:" + m, np.zeros((s.n, 2, 3)))
                                      for _, s, _ in self.segments]) for m in ARM_MODES}
        weights = {m: np.concatenate([s.channels.get("weight:" + m, np.zeros((s.n, 2)))
                                      for _, s, _ in self.segments]) for m in ARM_MODES}
        for off, seg, blend in self.segments[1:]:
            b = min(blend, seg.n)
            w = smoothstep((np.arange(b) + 1) / (b + 1))

            def fade(x, delta):
                x[off:off + b] += delta * (1 - w).reshape(-1, *([1] * (x.ndim - 1)))
            fade(pelvis, pelvis[off - 1] - pelvis[off])
            fade(yaw, yaw[off - 1] - yaw[off])
            for k in list(channels) + list(amps):
                x = channels[k] if k in channels else amps[k]
                fade(x, x[off - 1] - x[off])
            for m in ARM_MODES:
                # Hand targets cross-fade by each side's share of the weight: the old pose lets
                # go as the new one takes hold, with no jump in where the hand is pulled.
                wp, tp = weights[m][off - 1].copy(), targets[m][off - 1].copy()
                wn, tn = weights[m][off:off + b].copy(), targets[m][off:off + b].copy()
                old, new = wp[None] * (1 - w)[:, None], wn * w[:, None]
                total = old + new
                mix = (old[..., None] * tp[None] + new[..., None] * tn) / np.maximum(total, 1e-9)[..., None]
                targets[m][off:off + b] = np.where(total[..., None] > 0, mix, tn)
                weights[m][off:off + b] = total
        return channels, amps, pelvis, yaw, targets, weights

    def _controls(self, channels, amps, pelvis, yaw, targets, weights) -> tuple[Controls, np.ndarray]:
        """Controls of every frame, with the gait oscillations in phase with the actual landings;
        and the pelvis [n, 3] swayed and bobbing (its height is fitted to the legs next)."""
        n_all = self.n
        a = gait_phase(self.plants, n_all)
        lands = sorted(p.land for side in self.plants for p in side[1:])
        half = 0.5 * (np.median(np.diff(lands)) if len(lands) > 1 else 15.0)
        t = np.arange(n_all, dtype=float)
        a_mid = np.interp(t + half, t, a, right=0.0)
        c = Controls.zeros(n_all)
        for k, v in channels.items():
            c.set(k, v.copy())
        c.yaw = yaw + amps["rot"] * a
        c.spine_twist = c.spine_twist - 1.6 * amps["rot"] * a
        c.arm_flex = c.arm_flex + amps["swing"][:, None] * a[:, None] * np.array((1.0, -1.0))
        lateral = np.stack([-np.sin(yaw), np.cos(yaw)], -1)
        pelvis = pelvis.copy()
        pelvis[:, :2] += lateral * (amps["sway"] * a_mid)[:, None]
        pelvis[:, 2] += amps["bob"] * (1 - 2 * a * a)
        c.roll = c.roll + amps["roll"] * a_mid
        for m in ARM_MODES:
            c.arm_target[m], c.arm_weight[m] = targets[m], np.clip(weights[m], 0.0, 1.0)
        return c, pelvis

    def _fit_legs(self, c: Controls, pelvis: np.ndarray) -> np.ndarray:
        """Set the pelvis and the feet of `c`. The pelvis never goes higher than the planted legs
        reach; then the feet; then check the swing feet too (a long last step), lower once more
        where needed, and re-solve the feet. Returns the foot state [n, 2] (FLAT, TOE, ...)."""
        body = self.body
        surface = self.scene.surface_height
        obstacles = self.scene.boxes[~np.isin(self.scene.kind, WALKABLE + (CEILING,))]
        z = lower_to_limit(pelvis[:, 2], pelvis_height_limit(body, self.plants, pelvis[:, :2], c.yaw, self.n))
        for it in range(3):
            c.pelvis = np.concatenate([pelvis[:, :2], z[:, None]], 1)
            hips = hip_positions(body, c)
            c.toe, c.foot_yaw, c.foot_pitch, state = foot_tracks(body, self.plants, hips, surface, obstacles)
            ankle = ankle_from_toe(body, c.toe, c.foot_yaw, c.foot_pitch)
            v = hips - ankle
            d = np.linalg.norm(v, axis=-1)
            reach = LEG_REACH * body.leg_length[None, :] + 0.003
            if it == 2 or not np.any(d > reach):
                break
            # Lower the hip just enough to bring each over-stretched leg back within reach.
            horiz2 = np.sum(v[..., :2] ** 2, -1)
            need = np.where(d > reach, v[..., 2] - np.sqrt(np.maximum(reach ** 2 - horiz2, 0.0)), 0.0)
            z = lower_to_limit(z, z - need.max(1), margin=0.0)
        return state

    def _contacts(self, x: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Contact ground truth: planted feet, the seat under a sitter, hands on their surface.
        Returns (contact [n, 22] bool, where [n, 22, 3] the touched point)."""
        n_all = self.n
        contact = np.zeros((n_all, 22), bool)
        where = np.zeros((n_all, 22, 3))
        ground = np.zeros((n_all, 2))
        for side in range(2):
            for p in self.plants[side]:
                a0, b0 = max(p.land, 0), min(p.lift, n_all - 1)
                ground[a0:b0 + 1, side] = p.ground
        for side in range(2):
            flat = state[:, side] == FLAT
            toe_down = flat | (state[:, side] == TOE)
            contact[:, ANKLE[side]] = flat
            contact[:, FOOT[side]] = toe_down
            where[:, ANKLE[side], :2] = x[:, ANKLE[side], :2]
            where[:, FOOT[side], :2] = x[:, FOOT[side], :2]
            where[:, ANKLE[side], 2] = ground[:, side]
            where[:, FOOT[side], 2] = ground[:, side]
        seat = np.concatenate([s.seat if s.seat is not None else np.zeros(s.n, bool) for _, s, _ in self.segments])
        seat_z = np.concatenate([np.full(s.n, s.seat_point[2] if s.seat_point is not None else 0.0)
                                 for _, s, _ in self.segments])
        for j in (PELVIS, *HIP):
            contact[:, j] = seat
            where[:, j, :2] = x[:, j, :2]
            where[:, j, 2] = seat_z
        hands = self._hand_contacts()
        hand_pts = np.concatenate([np.broadcast_to(s.hand_points if s.hand_points is not None else np.zeros((2, 3)),
                                                   (s.n, 2, 3)) for _, s, _ in self.segments])
        for side in range(2):
            contact[:, WRIST[side]] = hands[:, side]
            where[:, WRIST[side]] = hand_pts[:, side]
        return contact, where


def _push_out(p, lo, hi, margin):
    """Displacement [N, 3] moving points p out of the boxes they are in (grown by margin), along
    the shallowest way out (never down through a floor: only sideways or up)."""
    d = np.zeros_like(p)
    glo, ghi = lo - margin, hi + margin
    inside = np.all((p[:, None] > glo[None]) & (p[:, None] < ghi[None]), -1)      # [N, K]
    for i, k in np.argwhere(inside):
        q = p[i] + d[i]
        if not np.all((q > glo[k]) & (q < ghi[k])):
            continue
        cand = np.array([glo[k, 0] - q[0], ghi[k, 0] - q[0], glo[k, 1] - q[1], ghi[k, 1] - q[1],
                         ghi[k, 2] - q[2]])
        j = int(np.argmin(np.abs(cand)))
        d[i, (0, 0, 1, 1, 2)[j]] += cand[j]
    return d


def _keep_hands_out(body, c, x, scene, hand_contact, margin=0.025):
    """Arms are not planned around furniture; where an elbow or wrist (not touching on purpose)
    would enter a solid, steer the wrist out by arm IK, eased in and out over ~0.3 s. Repeated
    until nothing is left inside (each pass corrects what the previous one left)."""
    n = len(x)
    if c.hand_override is None:
        c.hand_override, c.hand_override_weight = np.zeros((n, 2, 3)), np.zeros((n, 2))
    for _ in range(6):
        fix = np.zeros((n, 2, 3))
        bad = np.zeros((n, 2), bool)
        for side in range(2):
            for j, gain in ((WRIST[side], 1.0), (ELBOW[side], 1.5)):     # an elbow moves less than its wrist
                d = _push_out(x[:, j], scene.lo, scene.hi, margin)
                hit = np.any(d != 0, -1) & ~hand_contact[:, side]
                fix[hit, side] += gain * d[hit]
                bad[:, side] |= hit
        if not bad.any():
            break
        for side in range(2):
            w = _spread(bad[:, side].astype(float), 5)
            dd = np.stack([_spread_signed(fix[:, side, a], 5) for a in range(3)], -1)
            target = x[:, WRIST[side]] + dd
            grow = w > 0
            # Where already steered, keep steering from where the wrist now is.
            c.hand_override[grow, side] = target[grow]
            c.hand_override_weight[:, side] = np.maximum(c.hand_override_weight[:, side], w)
        x = solve_pose(body, c)
    return x


def _spread(b, r):
    """Max-filter of radius r then a smooth ramp: 1 on and near flagged frames, easing to 0."""
    n = len(b)
    pad = np.pad(b, r)
    wide = np.max(np.stack([pad[i:i + n] for i in range(2 * r + 1)]), 0)
    k = np.hanning(2 * r + 3)[1:-1]
    out = np.convolve(np.pad(wide, r), k / k.max(), mode="valid") / (k.sum() / k.max())
    return np.clip(np.maximum(out * 1.6, b), 0.0, 1.0)


def _spread_signed(v, r):
    """Like _spread for a signed correction: the largest-magnitude value nearby, eased."""
    n = len(v)
    pad = np.pad(v, r)
    stack = np.stack([pad[i:i + n] for i in range(2 * r + 1)])
    idx = np.abs(stack).argmax(0)
    wide = stack[idx, np.arange(n)]
    k = np.hanning(2 * r + 3)[1:-1]
    sm = np.convolve(np.pad(wide, r), k / k.sum(), mode="valid")
    return np.where(np.abs(sm) > np.abs(v), sm, v)
