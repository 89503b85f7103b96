"""The demo's world: a generated room with stairs, a chair and a table, and a walk toward the chair.

`demo_world(seed)` searches the synthetic world's scenes from `seed` on for one with a flight of
stairs, a chair (a small seat with a backrest) and a table top, and acts a character walking from a
free spot at least `min_walk` metres away to that chair and sitting down. The Blender demo keys
the walk up to `forecast_frame` (the chair 2.5 m ahead) on a rig and forecasts from there; the rest of the motion is the
ground truth the forecast can be compared with. numpy only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .activities import stance_at, try_activity
from .character import sample_body
from .layout import generate_scene
from .locomotion import sample_gait
from .scenes import FURNITURE, KIND_NAMES, Scene, Seat, points_in_boxes, surface_height
from .timeline import TAG, Timeline


@dataclass
class DemoWorld:
    scene: Scene
    seat: Seat                  # the chair walked to
    joints: np.ndarray          # [F, 22, 3] the whole motion (world, metres, 30 fps)
    forecast_frame: int         # index of the last observed frame (the walk is keyed up to here)
    seed: int

    @property
    def boxes(self) -> np.ndarray:
        """[K, 6] solid boxes (xmin, ymin, zmin, xmax, ymax, zmax)."""
        return self.scene.boxes

    @property
    def kinds(self) -> list[str]:
        """[K] what each box is (floor, wall, step, furniture, ...)."""
        return [KIND_NAMES[k] for k in self.scene.kind]


def _chair(scene: Scene, level: int) -> Seat | None:
    chairs = [s for s in scene.seats if s.level == level and s.backrest and s.depth < 0.6]
    return chairs[0] if chairs else None


def _has_table(scene: Scene) -> bool:
    tops = [t for t in scene.touches if not t.vertical and 0.6 < t.point[2] - scene.levels[t.level].z < 0.85]
    return bool(tops)


def demo_world(seed: int = 0, min_walk: float = 3.0, tries: int = 400) -> DemoWorld:
    """The first scene from `seed` on that has stairs, a chair and a table, with a walk of at least
    `min_walk` m to the chair that ends by sitting on it. Deterministic for a seed."""
    for s in range(seed, seed + tries):
        rng = np.random.default_rng([s, 2022])
        scene = generate_scene(rng, f"demo_{s}")
        if not scene.flights or not _has_table(scene):
            continue
        seat = _chair(scene, 0)
        if seat is None:
            continue
        body = sample_body(rng, height=1.75)
        gait = sample_gait(rng, body)
        free = np.argwhere(scene.levels[0].free)
        if not len(free):
            continue
        xy = (free + 0.5) * 0.05
        far = np.linalg.norm(xy - seat.front, axis=1)
        ok = np.nonzero((far > min_walk) & (far < min_walk + 2.5))[0]
        if not len(ok):
            continue
        start_xy = xy[rng.choice(ok)]
        to_seat = seat.front - start_xy
        stance = stance_at(body, gait, scene, 0, start_xy, float(np.arctan2(to_seat[1], to_seat[0])))
        scene.seats = [seat]                   # the walk goes to this chair and no other
        tl = Timeline(body, scene, stance)
        if not try_activity(tl, "sit", body, gait, scene, rng, reach=min_walk + 6.0, repeat=0.0):
            continue
        motion = tl.finish()
        sitting = np.nonzero(motion.tag == TAG["sit"])[0]
        if not len(sitting):
            continue
        # Forecast from the walk when the chair is 2.5 m ahead: the next 2 s walk on toward it.
        dist = np.linalg.norm(motion.joints[:, 0, :2] - seat.front, axis=1)
        close = np.nonzero(dist < 2.5)[0]
        frame = int(close[0]) if len(close) else -1
        if frame < 45 or frame + 60 > sitting[0]:
            continue
        return DemoWorld(scene=scene, seat=seat, joints=motion.joints.astype(np.float64),
                         forecast_frame=frame, seed=s)
    raise RuntimeError(f"no demo scene with stairs, a chair and a table among seeds {seed}..{seed + tries - 1}")


def check_forecast(world: DemoWorld, root: np.ndarray, feet: np.ndarray) -> dict:
    """What the demo promises of a forecast. root [T, 3] the forecast pelvis; feet [T, F, 3] the
    forecast ankle and toe joints (world, metres, the heads of the keyed bones).

    Returns {"heading_to_chair", "deepest_foot_mm", "root_in_furniture_frames", "ok", "problems"}.
    """
    scene, seat = world.scene, world.seat
    start = world.joints[world.forecast_frame, 0]
    d0 = np.linalg.norm(seat.front - start[:2])
    d1 = np.linalg.norm(seat.front - root[-1, :2])
    travel = root[-1, :2] - start[:2]
    toward = float(travel @ (seat.front - start[:2]) / max(np.linalg.norm(travel) * d0, 1e-9))
    flat = feet.reshape(-1, 3)
    ground = surface_height(scene.boxes, flat[:, :2], below=flat[:, 2] + 0.05)
    sink = np.nan_to_num(ground - flat[:, 2], nan=0.0)
    deepest = float(max(sink.max(), 0.0) * 1000)
    furniture = scene.boxes[scene.kind == FURNITURE]
    inside = points_in_boxes(root, furniture) if len(furniture) else np.zeros(len(root), bool)
    problems = []
    if not (d1 < d0 and toward > 0.5):
        problems.append(f"the forecast does not head toward the chair (distance {d0:.2f} m -> {d1:.2f} m, "
                        f"direction cosine {toward:.2f})")
    if deepest > 20.0:
        problems.append(f"a foot sinks {deepest:.0f} mm into the floor or a tread (at most 20 mm)")
    if inside.any():
        problems.append(f"the root passes through furniture at {int(inside.sum())} forecast frames")
    return {"distance_to_chair_m": [float(d0), float(d1)], "heading_cosine": toward,
            "deepest_foot_mm": deepest, "root_in_furniture_frames": int(inside.sum()),
            "ok": not problems, "problems": problems}
