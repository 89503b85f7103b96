"""Operators (idname prefix `contact_forecast.`): thin wrappers that gather, call one function, report.

Every forecast setting (settings.SETTINGS) is an operator property, so batch code needs no UI; a
property left unset takes the Forecast panel's value (scene.contact_forecast), then the API's default.
"""
import traceback

import bpy

from .. import api
from .. import settings as settings_table
from ..environment import torch_status as status
from ..environment.weights import preferences_of
from ..errors import ForecastError
from ..read.armature import armature_object
from .preferences import install_source_items
from .properties import panel_forecast_settings, record_failure, record_result, settings_of


class CONTACT_FORECAST_OT_check_environment(bpy.types.Operator):
    """Report the add-on version, the engines that can run the forecast and the model's skeletons"""
    bl_idname = "contact_forecast.check_environment"
    bl_label = "Check Environment"
    bl_options = {'REGISTER'}

    def execute(self, context):
        try:
            names = status.known_skeleton_names()
        except ImportError as ex:
            self.report({'ERROR'}, f"The forecast model could not be loaded: {ex}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Contact Forecast {status.addon_version()}; {status.torch_status()}; "
                              f"skeletons: {', '.join(names)}")
        return {'FINISHED'}


def _target_armature(op, context):
    """The operator's armature: its property, else the panel's, else the active object."""
    if op.armature:
        return op.armature
    panel = settings_of(context).armature
    if panel is not None:
        return panel
    return context.active_object


def _unexpected(op, context, what: str):
    trace = traceback.format_exc()
    print(trace)
    op.report({'ERROR'}, f"{what} failed unexpectedly ({trace.strip().splitlines()[-1]}); "
                         f"the details are in the system console")
    return {'CANCELLED'}


class CONTACT_FORECAST_OT_forecast(bpy.types.Operator):
    """Forecast the armature's next seconds from its past motion and the scene, and key them into a forecast action"""
    # and one property per forecast setting (settings.SETTINGS), added below the class
    bl_idname = "contact_forecast.forecast"
    bl_label = "Forecast"
    bl_options = {'REGISTER', 'UNDO'}
    _steps = None
    _timer = None

    armature: bpy.props.StringProperty(
        name="Armature", description="Armature object name (empty: the panel's or the active one)")
    frame: bpy.props.IntProperty(name="Frame", default=-1, description="Last observed frame (-1: the current frame)")

    def settings(self, context) -> settings_table.ForecastSettings:
        """Each setting from this operator where it was given, else from the panel, else the default."""
        return panel_forecast_settings(context, {s.name: getattr(self, s.name) for s in settings_table.SETTINGS
                                                 if self.properties.is_property_set(s.name)})

    def execute(self, context):
        """All steps at once (scripts, headless); the window's progress indicator follows."""
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            result = api.forecast(context, _target_armature(self, context),
                                  None if self.frame < 0 else self.frame, self.settings(context),
                                  progress=lambda f, _text: wm.progress_update(int(100 * f)))
        except ForecastError as e:
            return self._failed(context, e)
        except Exception:
            return _unexpected(self, context, "The forecast")
        finally:
            wm.progress_end()
        return self._done(context, result)

    def invoke(self, context, event):
        """In the interface: one step per timer event, progress in the status bar, Esc cancels."""
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._steps = api.forecast_steps(context, _target_armature(self, context),
                                             None if self.frame < 0 else self.frame, self.settings(context))
        except ForecastError as e:
            return self._failed(context, e)
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type == 'ESC':
            self._steps.close()         # the steps undo what they did: the file is as before
            self._stop(context)
            self.report({'WARNING'}, "Forecast cancelled: nothing was changed")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'RUNNING_MODAL'}    # nothing else reaches the scene while the forecast reads it
        try:
            fraction, text = next(self._steps)
        except StopIteration as done:
            self._stop(context)
            return self._done(context, done.value)
        except ForecastError as e:
            self._stop(context)
            return self._failed(context, e)
        except Exception:
            self._stop(context)
            return _unexpected(self, context, "The forecast")
        context.window_manager.progress_update(int(100 * fraction))
        context.workspace.status_text_set(f"Contact Forecast: {text} ({100 * fraction:.0f} %) · Esc to cancel")
        return {'RUNNING_MODAL'}

    def _stop(self, context) -> None:
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)

    def _failed(self, context, error: ForecastError):
        record_failure(context, str(error))
        self.report({'ERROR'}, str(error))
        return {'CANCELLED'}

    def _done(self, context, result):
        record_result(context, result)
        self.report({'INFO'}, f"Forecast keyed on {result.armature} ({settings_of(context).last_timings})")
        for w in result.warnings:
            self.report({'WARNING'}, w)
        return {'FINISHED'}


for _setting in settings_table.SETTINGS:
    CONTACT_FORECAST_OT_forecast.__annotations__[_setting.name] = settings_table.blender_property(
        bpy, _setting, for_panel=False)


class CONTACT_FORECAST_OT_clear(bpy.types.Operator):
    """Remove the forecast from the armature and show its own action again"""
    bl_idname = "contact_forecast.clear"
    bl_label = "Clear"
    bl_options = {'REGISTER', 'UNDO'}

    armature: bpy.props.StringProperty(name="Armature")

    def execute(self, context):
        try:
            kept = api.clear(context, _target_armature(self, context))
        except ForecastError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        except Exception:
            return _unexpected(self, context, "Clear")
        panel = settings_of(context)
        panel.last_summary, panel.last_timings, panel.last_warnings = "", "", ""
        if kept:
            self.report({'INFO'}, kept[0].upper() + kept[1:])
        return {'FINISHED'}


class CONTACT_FORECAST_OT_clear_orphaned(bpy.types.Operator):
    """Remove what the forecasts of deleted armatures left behind: actions, contact empties, previews"""
    bl_idname = "contact_forecast.clear_orphaned"
    bl_label = "Clear Orphaned Forecasts"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        try:
            count = api.clear_orphaned(context)
        except Exception:
            return _unexpected(self, context, "Clear Orphaned Forecasts")
        self.report({'INFO'}, f"Removed {count} data-blocks left by forecasts of deleted armatures"
                    if count else "No orphaned forecasts")
        return {'FINISHED'}


class CONTACT_FORECAST_OT_apply(bpy.types.Operator):
    """Write the forecast into the armature's own action (a key every few frames), then clear it"""
    bl_idname = "contact_forecast.apply"
    bl_label = "Apply"
    bl_options = {'REGISTER', 'UNDO'}

    armature: bpy.props.StringProperty(name="Armature")
    key_step: bpy.props.IntProperty(name="Key Every", default=1, min=1, max=30)

    def execute(self, context):
        step = self.key_step if self.properties.is_property_set("key_step") else settings_of(context).key_step
        try:
            armature = _target_armature(self, context)
            shared = api.sharing_the_action(context, armature)
            count = api.apply(context, armature, step)
        except ForecastError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        except Exception:
            return _unexpected(self, context, "Apply")
        self.report({'INFO'}, f"Applied the forecast: {count} keys written")
        if shared:
            self.report({'WARNING'}, f"The action is shared: {', '.join(map(repr, shared))} moved with it "
                                     f"(give a rig its own copy of the action to apply to it alone)")
        return {'FINISHED'}


class CONTACT_FORECAST_OT_export_joint_map(bpy.types.Operator):
    """Write the armature's joint map (as detected or chosen) to a JSON file you can edit"""
    bl_idname = "contact_forecast.export_joint_map"
    bl_label = "Export Joint Map"
    bl_options = {'REGISTER'}

    armature: bpy.props.StringProperty(name="Armature")
    filepath: bpy.props.StringProperty(subtype='FILE_PATH')
    filter_glob: bpy.props.StringProperty(default="*.json", options={'HIDDEN'})

    def invoke(self, context, event):
        self.filepath = "joint_map.json"
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        from ..rig import joint_maps

        if not self.filepath:
            self.report({'ERROR'}, "Choose a file to write the joint map to")
            return {'CANCELLED'}
        try:
            obj = armature_object(_target_armature(self, context))
            resolved = api.resolve_joint_map(obj, settings_of(context).joint_map_choice())
            spec = joint_maps.JointMapSpec(id=f"{obj.name}", name=f"{obj.name} ({resolved.spec.name})",
                                           joints=dict(resolved.bones),
                                           prefix="", description=f"Exported from {obj.name}")
            joint_maps.write_joint_map_file(bpy.path.abspath(self.filepath), spec)
        except ForecastError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        except OSError as e:
            self.report({'ERROR'}, f"Cannot write {self.filepath}: {e.strerror or e}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Joint map written to {self.filepath}")
        return {'FINISHED'}


class CONTACT_FORECAST_OT_install_torch(bpy.types.Operator):
    """Install PyTorch for Contact Forecast into a folder of its own (not Blender's site-packages)"""
    bl_idname = "contact_forecast.install_torch"
    bl_label = "Install PyTorch"
    bl_options = {'REGISTER', 'INTERNAL'}

    source: bpy.props.EnumProperty(name="Source", items=install_source_items)
    path: bpy.props.StringProperty(name="Wheel or Folder", subtype='FILE_PATH',
                                   description="A torch .whl file, or a folder of wheels (offline install)")

    _installer = None
    _timer = None

    def _start(self, context):
        from ..environment import torch_install

        prefs = preferences_of(context)
        given = self.properties.is_property_set
        source = self.source if given("source") else (prefs.install_source if prefs else "LOCAL")
        path = self.path if self.properties.is_property_set("path") else (prefs.install_path if prefs else "")
        path = bpy.path.abspath(path) if path else ""
        problem = torch_install.check_source(source, path, bpy.app.online_access)
        if problem:
            return None, problem
        return torch_install.Installer(packages_folder(), source, path), None

    def execute(self, context):
        installer, problem = self._start(context)
        if problem:
            self.report({'ERROR'}, problem)
            return {'CANCELLED'}
        from ..environment import torch_install

        result = torch_install.install(installer.target, installer.source, installer.path,
                                       online_access=bpy.app.online_access,
                                       progress=lambda text: print(f"Contact Forecast: {text}"))
        return self._finish(context, result)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        installer, problem = self._start(context)
        if problem:
            self.report({'ERROR'}, problem)
            return {'CANCELLED'}
        try:
            installer.start()
        except OSError as e:
            self.report({'ERROR'}, f"pip could not be started: {e}")
            return {'CANCELLED'}
        self._installer = installer
        self._timer = context.window_manager.event_timer_add(0.25, window=context.window)
        context.window_manager.modal_handler_add(self)
        _set_install_status(context, "Starting pip")
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        from ..environment import torch_install

        if event.type == 'ESC':
            self._installer.cancel()
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        for line in self._installer.poll():
            text = torch_install.message_for(line)
            if text:
                _set_install_status(context, text)
        if not self._installer.done:
            return {'RUNNING_MODAL'}
        context.window_manager.event_timer_remove(self._timer)
        return self._finish(context, self._installer.finish())

    def _finish(self, context, result):
        from ..environment import torch_install

        if result.ok:
            torch_install.activate(self._folder())
            status.refresh()
        _set_install_status(context, result.message)
        self.report({'INFO'} if result.ok else {'ERROR'}, result.message)
        return {'FINISHED'} if result.ok else {'CANCELLED'}

    @staticmethod
    def _folder():
        return packages_folder()


def packages_folder() -> str:
    """Where Install PyTorch puts packages: a Python-version-specific folder in the add-on's user folder."""
    from .. import ADDON_PACKAGE
    from ..environment import torch_install

    return torch_install.packages_dir(bpy.utils.extension_path_user(ADDON_PACKAGE, path="", create=True))


def _set_install_status(context, text: str) -> None:
    prefs = preferences_of(context)
    if prefs is not None:
        prefs.install_status = text
    for window in getattr(context.window_manager, "windows", ()):
        for area in window.screen.areas:
            area.tag_redraw()
