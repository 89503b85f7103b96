"""What a character does in a scene: a string of activities, walked between.

Activities: sit on a seat, touch or lean on a wall / table / cabinet, step onto a box, take the
stairs to another level, idle, or wander to a random spot. A sequence works through an agenda:
three featured activities first (cycling over a data set, see `features_for`), then random
ones, the next one chosen among the nearest; seats, touches and boxes may be used twice in a
row. Each walk has its own speed (0.5-1.8 m/s, scaled down for short legs) and curve style. The
motion is acted for 3x the wanted length and the stretch richest in (featured) activity kept.
"""
from __future__ import annotations

import numpy as np

from .activities import MAX_ROUTE, affordance_places, standing_start, start_at_activity, try_activity
from .behaviours import idle
from .character import Body
from .locomotion import Gait
from .scenes import Scene
from .timeline import TAG, TAGS, Motion, Timeline, crop

FEATURES = ("sit", "touch", "step", "stairs", "idle")


def features_for(index: int) -> tuple[str, ...]:
    """The featured activities of sequence `index` of a data set: three of the five, every
    combination in turn (each behaviour featured in 3 of every 5 sequences). The cycle shifts by
    one every ten sequences, so a split that takes every tenth scene still gets them all."""
    return _COMBOS[(index + index // len(_COMBOS)) % len(_COMBOS)]


# All 10 ways to pick three of the five, each kind in 6 of them. The first opens the sequence
# and is nearly always kept, the third is the likeliest to be cropped: idling (easy to fit
# anywhere) comes last most often.
_COMBOS = (("touch", "sit", "step"), ("touch", "stairs", "sit"), ("sit", "touch", "idle"),
           ("stairs", "sit", "step"), ("step", "sit", "idle"), ("sit", "stairs", "idle"),
           ("touch", "step", "stairs"), ("step", "touch", "idle"), ("stairs", "touch", "idle"),
           ("step", "stairs", "idle"))


def act(body: Body, gait: Gait, scene: Scene, rng: np.random.Generator, frames: int,
        features: tuple = ()) -> Motion:
    """A motion of exactly `frames` frames (30 fps) of one character in the scene.

    The character works through an agenda, a random order of the activity kinds (a kind the
    scene cannot offer right now is retried later); `features` (of FEATURES) go first, so a
    data set that cycles through them covers every behaviour (see `features_for`). Most
    sequences open already at the first activity's spot."""
    chosen = _offered_features(scene, features)
    agenda = _Agenda(list(chosen), scene, rng)
    tl = _opening(body, gait, scene, rng, agenda)
    failures = 0
    # Act for longer than needed, then keep the stretch richest in activity.
    while tl.n < int(frames * 3.0):
        kind = agenda.nearest_next(tl.state.pelvis[:2])
        featured = kind in chosen
        if try_activity(tl, kind, body, gait, scene, rng, 7.0 if featured else MAX_ROUTE,
                        0.6 if featured else 0.15):
            failures = 0
            continue
        failures += 1
        if failures < 6:
            agenda.kinds.append(kind)              # perhaps possible from somewhere else
        else:
            seg, end = idle(body, gait, tl.state, rng, rng.uniform(1.0, 2.0), scene)
            tl.add(seg, end)
            failures = 0
    motion = tl.finish()
    tags = {"sit": "sit", "touch": "touch", "step": "step_up", "stairs": "stairs", "idle": "idle"}
    return crop(motion, _richest_start(motion.tag, frames, [tags[f] for f in chosen]), frames)


def _offered_features(scene: Scene, features) -> list[str]:
    """The featured kinds this scene can offer: each one asked for, else the next one in FEATURES."""
    offers = {"sit": bool(scene.seats), "touch": bool(scene.touches), "step": bool(scene.steps),
              "stairs": bool(scene.flights), "idle": True}
    chosen = []
    for f in features:
        i = FEATURES.index(f)
        f = next(g for g in FEATURES[i:] + FEATURES[:i] if offers[g] and g not in chosen)
        chosen.append(f)
    return chosen


class _Agenda:
    """The kinds of activity still to do, refilled in a random order when it runs out."""

    def __init__(self, kinds: list[str], scene: Scene, rng):
        self.kinds, self.scene, self.rng = kinds, scene, rng

    def refill(self):
        rng = self.rng
        if not self.kinds:
            # Stairs twice (a flight is over in a couple of seconds); seats and touches are the
            # likeliest to be out of reach, so they come up more often, as do step-ups.
            kinds = ["sit", "touch", "step", "stairs", "stairs", "idle"] + [
                k for k, p in (("sit", 0.6), ("touch", 0.4), ("step", 0.5)) if rng.random() < p]
            self.kinds.extend(str(k) for k in rng.permutation(kinds))
            if rng.random() < 0.3:
                self.kinds.insert(int(rng.integers(0, len(self.kinds) + 1)), "wander")

    def next_kind(self) -> str:
        self.refill()
        return self.kinds.pop(0)

    def nearest_next(self, here: np.ndarray) -> str:
        """Of the next three on the agenda, the one whose nearest place is closest to `here` [2]
        (short walks between activities, as in life)."""
        self.refill()
        best, best_d = 0, np.inf
        for j, kind in enumerate(self.kinds[:3]):
            places = affordance_places(self.scene, kind)
            d = 0.0 if kind in ("idle", "wander") else (
                np.linalg.norm(places - here, axis=1).min() if len(places) else np.inf)
            if d + self.rng.uniform(0, 1.0) < best_d:
                best, best_d = j, d
        return self.kinds.pop(best)


def _opening(body: Body, gait: Gait, scene: Scene, rng, agenda: _Agenda) -> Timeline:
    """The timeline's start: already at the first activity's spot and doing it, or (when that kind
    cannot start there) standing somewhere free, now and then idling first."""
    start = None
    first = agenda.next_kind()
    if first != "idle" and first != "wander":
        start = start_at_activity(body, gait, scene, rng, first, agenda.kinds[0] if agenda.kinds else None)
        if start is not None and first == "stairs":
            agenda.kinds.insert(0, "stairs")       # standing near the flight; now take it
    if start is None:
        agenda.kinds.insert(0, first)
        tl = Timeline(body, scene, standing_start(body, gait, scene, rng))
        if rng.random() < 0.2:
            seg, end = idle(body, gait, tl.state, rng, rng.uniform(0.5, 2.0), scene)
            tl.add(seg, end)
        return tl
    stance, perform = start
    tl = Timeline(body, scene, stance)
    for seg, end in perform(tl):
        tl.add(seg, end, int(rng.integers(9, 16)))
    tl.state.exit = stance.exit
    return tl


def _richest_start(tag: np.ndarray, frames: int, featured=()) -> int:
    """Start frame of the `frames`-long stretch to keep: the one holding the most featured kinds
    (at least 20 frames of each, or all of it when shorter; the first of them preferred), then the
    most activity; the score is concave in each kind's frame count, so several kinds beat one
    long sit."""
    names = [k for k in TAGS if k != "walk"]
    onehot = np.stack([tag == TAG[k] for k in names], 1).astype(float)
    cum = np.concatenate([np.zeros((1, len(names))), np.cumsum(onehot, 0)])
    starts = np.arange(0, len(tag) - frames + 1, 10)
    counts = cum[starts + frames] - cum[starts]                       # [S, kinds]
    # Idling is everywhere (and easy): it counts half, leaving room for the other kinds.
    score = (np.sqrt(np.minimum(counts, 150)) * np.where(np.array(names) == "idle", 0.5, 1.0)).sum(1)
    if featured:
        need = [names.index(f) for f in featured]
        total = onehot[:, need].sum(0)
        held = (counts[:, need] >= np.minimum(20, total)) & (total > 0)
        # As many featured kinds as fit, the opening one above all (it is first for a reason).
        score = score + 1000.0 * held.sum(1) + 600.0 * held[:, 0] + np.minimum(counts[:, need], 240).sum(1) / 20.0
    return int(starts[int(np.argmax(score))])
