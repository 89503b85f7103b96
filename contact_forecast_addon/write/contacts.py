"""What a keyed forecast shows besides the rig: the contact-point empties and the contact-map preview,
owned by the forecast (in a collection of its own)."""
from __future__ import annotations

import time

import numpy as np

from ...model.skeleton import SMPLX22
from ..blender_data import ownership
from ..errors import ForecastError
from ..rig.frame_rate import resample_nearest
from . import empties, preview

KEPT_POINTS = 256      # scene points an extended forecast keeps per block for its preview
MIN_MAP = 0.01         # ... those whose contact value reaches this somewhere in the block


def preview_joint_index(settings) -> int | None:
    """The model joint the preview shows (None: the maximum over joints); a bad name is a bad input."""
    if not settings.preview_joint:
        return None
    if settings.preview_joint not in SMPLX22.joints:
        raise ForecastError(f"There is no joint {settings.preview_joint!r} to preview the contact map of: "
                            f"choose one of {', '.join(SMPLX22.joints)}, or none for the largest over all joints")
    return SMPLX22.index(settings.preview_joint)


def show_contacts(context, prep, result, settings,
                   model_fps: float, mpu: float, preview_joint: int | None) -> None:
    """The contact empties and the contact-map preview of a keyed forecast, owned by it (in a
    collection of its own). Anything failing here removes the whole forecast, then raises."""
    obj = prep.obj
    points = result.scene_points
    contacts = resample_nearest(result.contact_points, model_fps, prep.scene_fps, prep.count)
    make_empties = settings.contact_empties and bool((contacts[..., 3] > 0.5).any())
    make_preview = settings.contact_preview and len(points) > 0 and result.contact_maps.shape[-1] == len(points)
    if not (make_empties or make_preview):
        return
    try:
        collection = ownership.forecast_collection(context, obj)
        if make_empties:
            t0 = time.perf_counter()
            made = empties.create_contact_empties(obj, collection, result.frames, contacts,
                                                          SMPLX22.joints, size=0.06 / mpu)
            ownership.own(obj, *made)
            result.contact_empties = [x.name for x in made if x.id_type == 'OBJECT']
            prep.timings["contact_empties"] = time.perf_counter() - t0
        if make_preview:
            t0 = time.perf_counter()
            values = preview.frame_values(result.contact_maps, preview_joint, model_fps,
                                                  prep.scene_fps, prep.count)
            label = "all joints" if preview_joint is None else SMPLX22.joints[preview_joint]
            made = preview.create_contact_preview(obj, collection, points, result.frames, values,
                                                          radius=0.02 / mpu, label=label)
            ownership.own(obj, *made)
            result.preview = made[0].name
            prep.timings["preview"] = time.perf_counter() - t0
    except BaseException:
        ownership.remove_forecast(obj)                # leave no half-made forecast behind
        raise


def joined_blocks(blocks: list, points: list, future: int, total: int) -> tuple[np.ndarray, np.ndarray]:
    """The scene points [N, 3] and contact maps [F, J, N] of an extended forecast's blocks: one block's
    as they are; of several, each block's points touched most (at most KEPT_POINTS above MIN_MAP) with
    their maps over that block's frames, zero elsewhere."""
    if len(blocks) == 1:
        return points[0], blocks[0][1][0, :total]
    kept = []
    for (_, maps), pts in zip(blocks, points):
        peak = maps[0].max(axis=(0, 1))
        order = np.argsort(-peak)[:KEPT_POINTS]
        kept.append(order[peak[order] >= MIN_MAP])
    out = np.zeros((total, blocks[0][1].shape[2], sum(len(k) for k in kept)), np.float32)
    at = 0
    for b, ((_, maps), keep) in enumerate(zip(blocks, kept)):
        frames = slice(b * future, min(total, (b + 1) * future))
        out[frames, :, at:at + len(keep)] = maps[0, :frames.stop - frames.start][:, :, keep]
        at += len(keep)
    return np.concatenate([pts[keep] for pts, keep in zip(points, kept)]), out
