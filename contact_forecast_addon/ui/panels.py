"""The "Forecast" tab of the 3D View sidebar (N panel)."""
from __future__ import annotations

import bpy

from .properties import settings_of


class VIEW3D_PT_contact_forecast(bpy.types.Panel):
    bl_idname = "VIEW3D_PT_contact_forecast"
    bl_label = "Contact Forecast"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Forecast"

    def draw(self, context):
        from .. import api

        layout = self.layout
        panel = settings_of(context)
        layout.prop(panel, "armature")
        layout.prop(panel, "joint_map")
        if panel.joint_map == 'FILE':
            layout.prop(panel, "joint_map_file")
        armature = panel.armature or (context.active_object if context.active_object is not None
                                      and context.active_object.type == 'ARMATURE' else None)
        if armature is not None:
            ok, text = api.describe_joint_map(armature, panel.joint_map_choice())
            layout.label(text=text, icon='CHECKMARK' if ok else 'ERROR')
            layout.operator("contact_forecast.export_joint_map")
        info = api.checkpoint_info(context)
        row = layout.row()
        row.prop(panel, "contact_distance")
        if panel.contact_distance == 0 and info is not None:
            row.label(text=f"{info['contact_distance']:g} m (the weights')")
        row = layout.row()
        row.prop(panel, "frames")
        if panel.frames == 0 and info is not None:
            row.label(text=f"all {info['future']}")
        layout.prop(panel, "contact_cleanup")
        if panel.contact_cleanup:
            row = layout.row(align=True)
            row.prop(panel, "feet_contact")
            row.prop(panel, "hands_contact")
            layout.prop(panel, "cleanup_distance")
        layout.prop(panel, "include_collection")
        layout.prop(panel, "exclude_collection")
        layout.prop(panel, "contact_empties")
        layout.prop(panel, "contact_preview")
        if panel.contact_preview:
            layout.prop(panel, "preview_joint")
        layout.prop(panel, "motion_paths")

        box = layout.box()
        if info is None:
            box.label(text="Checkpoint: not loaded (see the add-on's preferences)")
        else:
            box.label(text=f"Past {info['past']} · future {info['future']} frames at {info['fps']:g} fps")
            box.label(text=f"σ {info['sigma']:g} m · radius {info['radius']:g} m · {info['num_points']} points")

        row = layout.row(align=True)
        row.operator("contact_forecast.forecast")
        row.operator("contact_forecast.clear")
        row = layout.row(align=True)
        row.operator("contact_forecast.forecast", text="Extend").extend = True
        row.prop(panel, "extend_to")
        row = layout.row(align=True)
        row.prop(context.window_manager, "contact_forecast_live", toggle=True, icon='REC')
        row.prop(panel, "live_delay")
        row = layout.row(align=True)
        row.operator("contact_forecast.apply")
        row.prop(panel, "key_step")
        if api.has_orphaned(context):
            layout.operator("contact_forecast.clear_orphaned", icon='TRASH')

        if panel.last_summary:
            box = layout.box()
            box.label(text=panel.last_summary, icon='ERROR' if panel.last_failed else 'INFO')
            if panel.last_timings:
                box.label(text=panel.last_timings)
            for line in panel.last_warnings.splitlines():
                box.label(text=line, icon='ERROR')
