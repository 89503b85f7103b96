"""The Forecast panel's settings, stored on the scene (scene.contact_forecast), and the last status.

The forecast settings the panel shows come from the one table (settings.SETTINGS); the panel adds
what is its own: the armature, the joint map as a list with a file, Apply's key step, the last status."""
import bpy

from ...model.skeleton import SMPLX22
from .. import settings as settings_table
from ..rig import joint_maps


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
    # and one property per forecast setting the panel stores (settings.SETTINGS), added below the class
    armature: bpy.props.PointerProperty(
        name="Armature", type=bpy.types.Object, poll=_is_armature,
        description="The character to forecast (empty: the active armature)")
    joint_map: bpy.props.EnumProperty(
        name="Joint Map", items=joint_map_items,
        description="Which bone is which model joint")
    joint_map_file: bpy.props.StringProperty(
        name="Joint Map File", subtype='FILE_PATH', description="A JSON joint map")
    key_step: bpy.props.IntProperty(
        name="Key Every", default=1, min=1, max=30,
        description="Apply writes a key every this many frames (and on the last)")
    live_delay: bpy.props.FloatProperty(
        name="Delay", default=0.3, min=0.0, max=5.0, subtype='TIME_ABSOLUTE', unit='TIME_ABSOLUTE',
        description="Live forecasts again this long after the last change to the past")
    # The last forecast, for the panel.
    last_armature: bpy.props.StringProperty()
    last_summary: bpy.props.StringProperty()
    last_timings: bpy.props.StringProperty()
    last_warnings: bpy.props.StringProperty()      # one per line
    last_failed: bpy.props.BoolProperty()

    def setting(self, setting: settings_table.Setting):
        """The API's value of one forecast setting as the panel holds it."""
        value = getattr(self, setting.name)
        if setting.ui == "collection":
            return value.name if value is not None else ""
        if setting.ui == "joint":
            return "" if value == 'MAX' else value
        return value

    def joint_map_choice(self) -> str:
        if self.joint_map == 'FILE':
            return self.joint_map_file or 'FILE'
        return self.joint_map


for _setting in settings_table.SETTINGS:
    if _setting.panel:
        ContactForecastSceneSettings.__annotations__[_setting.name] = settings_table.blender_property(
            bpy, _setting, for_panel=True, joint_items=PREVIEW_JOINT_ITEMS)


def settings_of(context) -> ContactForecastSceneSettings:
    return context.scene.contact_forecast


def panel_forecast_settings(context, given: dict | None = None) -> settings_table.ForecastSettings:
    """The forecast settings: each one from `given` where it is there, else the panel's, else the default."""
    panel = settings_of(context)
    given = given or {}
    values = {s.name: given[s.name] if s.name in given else panel.setting(s)
              for s in settings_table.SETTINGS if s.name in given or s.panel}
    if "joint_map" not in given:
        values["joint_map"] = panel.joint_map_choice() or settings_table.AUTO
    return settings_table.ForecastSettings(**values)


def format_timings(timings: dict) -> str:
    names = (("read_past", "read"), ("sample_scene", "scene"), ("contact_net", "contacts"),
             ("motion_net", "motion"), ("retarget", "solve"), ("keying", "keys"),
             ("contact_empties", "empties"), ("preview", "preview"), ("total", "total"))
    text = " · ".join(f"{label} {timings[k] * 1000:.0f} ms" for k, label in names if k in timings)
    blocks = timings.get("blocks", ())
    if len(blocks) > 1:
        text += f" · {len(blocks)} blocks " + " / ".join(f"{s * 1000:.0f}" for s in blocks) + " ms"
    return text


def record_result(context, result) -> None:
    """The panel's status after a forecast: what was keyed, the step times, the warnings."""
    panel = settings_of(context)
    panel.last_failed = False
    panel.last_armature = result.armature
    panel.last_summary = (f"{result.armature}: frames {result.frames[0]:g}-{result.frames[-1]:g} keyed, "
                          f"{result.contacts_found} joint contacts ({result.joint_map})")
    panel.last_timings = format_timings(result.timings)
    panel.last_warnings = "\n".join(result.warnings)


def record_failure(context, message: str) -> None:
    panel = settings_of(context)
    panel.last_failed, panel.last_summary = True, message
    panel.last_timings = panel.last_warnings = ""
