"""The Forecast panel's settings, stored on the scene (scene.contact_forecast), and the last status."""
import bpy

from ..model.skeleton import SMPLX22
from . import joint_maps


def joint_map_items(self, context):
    items = [("AUTO", "Auto-detect", "Detect the rig family from its bone names")]
    items += [(s.id, s.name, s.description) for s in joint_maps.presets()]
    items.append(("FILE", "JSON File", "A joint map file you wrote (see Export Joint Map)"))
    return items


# A fixed list (not a callback): Blender keeps the strings of enum items a callback returns only
# while Python does.
PREVIEW_JOINT_ITEMS = [("MAX", "All Joints", "The largest contact value over all joints")] + [
    (j, j.replace("_", " ").title(), f"The contact map of the {j.replace('_', ' ')}") for j in SMPLX22.joints]


def _is_armature(self, obj):
    return obj.type == 'ARMATURE'


class ContactForecastSceneSettings(bpy.types.PropertyGroup):
    armature: bpy.props.PointerProperty(
        name="Armature", type=bpy.types.Object, poll=_is_armature,
        description="The character to forecast (empty: the active armature)")
    joint_map: bpy.props.EnumProperty(
        name="Joint Map", items=joint_map_items,
        description="Which bone is which model joint")
    joint_map_file: bpy.props.StringProperty(
        name="Joint Map File", subtype='FILE_PATH', description="A JSON joint map")
    contact_distance: bpy.props.FloatProperty(
        name="Contact Distance", default=0.3, min=0.01, max=2.0, precision=3,
        description="A joint this close to the scene (metres) is in contact")
    frames: bpy.props.IntProperty(
        name="Frames to Key", default=60, min=1, max=600,
        description="How many of the forecast frames (at 30 fps) to key")
    contact_cleanup: bpy.props.BoolProperty(
        name="Contact Cleanup", default=True,
        description="Pin feet and hands in contact to their predicted contact points (two-bone IK)")
    include_collection: bpy.props.PointerProperty(
        name="Include", type=bpy.types.Collection,
        description="Sample only this collection's objects (empty: every visible mesh but the character)")
    exclude_collection: bpy.props.PointerProperty(
        name="Exclude", type=bpy.types.Collection, description="Never sample this collection's objects")
    contact_empties: bpy.props.BoolProperty(
        name="Contact Empties", default=True,
        description="An empty per joint in contact, keyed at its contact points (hidden while not in contact)")
    contact_preview: bpy.props.BoolProperty(
        name="Contact Map Preview", default=True,
        description="The sampled scene points as an object of their own, coloured by the predicted "
                    "contact values of the frame shown (renders without the add-on)")
    preview_joint: bpy.props.EnumProperty(
        name="Preview Joint", items=PREVIEW_JOINT_ITEMS,
        description="Whose contact map the preview shows")
    key_step: bpy.props.IntProperty(
        name="Key Every", default=1, min=1, max=30,
        description="Apply writes a key every this many frames (and on the last)")
    # The last forecast, for the panel.
    last_armature: bpy.props.StringProperty()
    last_summary: bpy.props.StringProperty()
    last_timings: bpy.props.StringProperty()
    last_warnings: bpy.props.StringProperty()      # one per line
    last_failed: bpy.props.BoolProperty()

    def preview_joint_choice(self) -> str:
        """The API's preview_joint: a model joint name, "" for the maximum over joints."""
        return "" if self.preview_joint == 'MAX' else self.preview_joint

    def joint_map_choice(self) -> str:
        if self.joint_map == 'FILE':
            return self.joint_map_file or 'FILE'
        return self.joint_map


def settings_of(context) -> ContactForecastSceneSettings:
    return context.scene.contact_forecast
