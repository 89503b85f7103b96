"""Contact-point empties: one empty per joint that gets a contact in the forecast, keyed at its
contact point on every forecast frame and shrunk to nothing while that joint is not in contact.

The tracks are plain numpy (`contact_tracks`); `create_contact_empties` writes them with the bulk
keying helpers (bpy is imported there only). Keys use constant interpolation: an empty sits on one
sampled scene point per frame, and appears or vanishes on the frame its joint's contact starts or ends.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CONTACT_PROP = "contact"        # keyed on each empty: 1 while its joint is in contact, else 0


@dataclass
class ContactTracks:
    joints: np.ndarray          # [M] joint indices that are in contact on some frame
    locations: np.ndarray       # [K, M, 3] contact points; held from the nearest contact while out of contact
    in_contact: np.ndarray      # [K, M] bool


def contact_tracks(contact_points: np.ndarray) -> ContactTracks:
    """Tracks of the joints that touch the scene: contact_points [K, J, 4] (x, y, z, flag) per keyed
    frame → their locations and flags. While a joint is out of contact its empty holds the previous
    contact point (before its first contact: the first one), so a hidden empty never wanders."""
    cp = np.asarray(contact_points, np.float64)
    flags = cp[..., 3] > 0.5                                          # [K, J]
    joints = np.flatnonzero(flags.any(axis=0))
    flags = flags[:, joints]
    k = np.arange(len(cp))[:, None]
    last = np.maximum.accumulate(np.where(flags, k, -1), axis=0)     # last contact frame so far
    first = np.argmax(flags, axis=0)                                 # [M] first contact frame
    source = np.where(last >= 0, last, first[None, :])               # [K, M] frame to take the point from
    locations = cp[source, joints[None, :], :3]
    return ContactTracks(joints=joints, locations=locations, in_contact=flags)


def create_contact_empties(obj, collection, frames: np.ndarray, contact_points: np.ndarray,
                           joint_names, size: float) -> list:
    """Make and key the contact empties of the forecast on armature `obj`, linked into `collection`.

    frames [K] scene frames keyed; contact_points [K, J, 4] world space in scene units at those frames;
    joint_names [J]; size: the empties' display size (scene units). Before the first and after the last
    forecast frame the empties are hidden. Returns the objects and their actions (to be owned).
    """
    import bpy

    tracks = contact_tracks(contact_points)
    frames = np.asarray(frames, np.float64)
    if not len(frames):
        return []
    # One frame before and after the forecast, hidden: the empties show only the forecast.
    outside = np.array([frames[0] - 1, frames[-1] + 1])
    made = []
    try:
        for m, joint in enumerate(tracks.joints):
            made += _keyed_empty(collection, f"{obj.name} contact {joint_names[joint]}", size, frames,
                                 outside, tracks.locations[:, m], tracks.in_contact[:, m])
    except BaseException:
        bpy.data.batch_remove([x for x in made if x is not None])     # nothing half-made stays behind
        raise
    return made


def _keyed_empty(collection, name, size, frames, outside, loc, in_contact) -> list:
    """One empty and its action, keyed on `frames` and the two `outside` frames (hidden there)."""
    import bpy

    from ..blender_data import keying

    empty = bpy.data.objects.new(name, None)
    action = None
    try:
        empty.empty_display_type = 'SPHERE'
        empty.empty_display_size = size
        empty[CONTACT_PROP] = 0.0
        collection.objects.link(empty)
        action = bpy.data.actions.new(f"{name} [forecast]")
        keying.assign_action(empty, action)
        bag = keying.channelbag(empty, action)
        x = np.concatenate([outside[:1], frames, outside[1:]])
        channels = [("location", i, np.concatenate([loc[:1, i], loc[:, i], loc[-1:, i]])) for i in range(3)]
        shown = np.concatenate([[0.0], in_contact.astype(np.float64), [0.0]])
        channels += [("scale", i, shown) for i in range(3)]
        channels.append((f'["{CONTACT_PROP}"]', 0, shown))
        for path, index, values in channels:
            fc = keying.ensure_fcurve(bag, path, index, "Contact")
            keying.add_keys(fc, x, values, interpolation='CONSTANT')
    except BaseException:
        bpy.data.batch_remove([x for x in (empty, action) if x is not None])
        raise
    return [empty, action]
