"""Helpers for the tests of what a forecast shows (write/): a forecast with settings, the IDs it may
create, and the evaluated contact-map preview."""
from __future__ import annotations

import numpy as np

PREFIX = "contact_map_"

IDS = ("actions", "objects", "meshes", "collections", "node_groups", "materials")

def ids(bpy) -> dict:
    return {name: sorted(x.name for x in getattr(bpy.data, name)) for name in IDS}

def forecast(blender, rig, frame=None, **settings):
    """A forecast with a contact distance generous enough that the random weights find contacts."""
    a = blender.api
    settings.setdefault("contact_distance", 0.6)
    return a.forecast(blender.bpy.context, rig, frame, settings=a.ForecastSettings(**settings))

def evaluated_preview(bpy, preview) -> dict:
    """The preview as evaluated for the current frame (through the depsgraph): per scene point its
    contact value and colour, gathered from the point clouds its Geometry Nodes make."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    parts = {"scene_point": [], "contact": [], "contact_color": [], "position": []}
    for inst in depsgraph.object_instances:
        if inst.object.type != 'POINTCLOUD' or inst.parent is None or inst.parent.original != preview:
            continue
        attrs = inst.object.data.attributes
        n = len(attrs["position"].data)
        for name, prop, width, dtype in (("scene_point", "value", 1, np.int32), ("contact", "value", 1, np.float32),
                                         ("contact_color", "color", 4, np.float32),
                                         ("position", "vector", 3, np.float32)):
            buf = np.empty(n * width, dtype)
            attrs[name].data.foreach_get(prop, buf)
            parts[name].append(buf.reshape(n, width) if width > 1 else buf)
    out = {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}
    order = np.argsort(out["scene_point"])
    return {k: v[order] for k, v in out.items()}


# -- contact-point empties -------------------------------------------------------------------------------------
