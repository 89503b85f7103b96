"""The contact-map previews held still while many frames are evaluated (bpy).

A preview follows the frame through its Geometry Nodes modifier (Scene Time), so every frame Blender
evaluates rebuilds every preview: about a millisecond each, for frames nobody looks at when the past is
read (31 frames) or motion paths are computed (one evaluation per path frame; 121 against 26 ms for a
2-second forecast's paths in `make bench`'s scene). `held_previews` turns their modifiers off in the
viewport for that time and back on after; the user's own modifiers are never touched.
"""
from __future__ import annotations

from contextlib import contextmanager

PREVIEW_TAG = "contact_forecast_shows"      # on a preview object: what its values are
PREVIEW_MODIFIER = "Contact Map"            # the preview's Geometry Nodes modifier


@contextmanager
def held_previews():
    """Within the block, every contact-map preview's modifier is off in the viewport (those already
    off stay so); after it, they are as they were, also when the block raises."""
    import bpy

    held = []
    for obj in bpy.data.objects:
        if obj.type != 'MESH' or PREVIEW_TAG not in obj:
            continue
        mod = obj.modifiers.get(PREVIEW_MODIFIER)
        if mod is not None and mod.type == 'NODES' and mod.show_viewport:
            mod.show_viewport = False
            held.append(mod)
    try:
        yield
    finally:
        for mod in held:
            mod.show_viewport = True
