"""Add-on preferences (Edit > Preferences > Add-ons > Contact Forecast): the engine, PyTorch (optional),
device, weights."""
import bpy

from .. import ADDON_PACKAGE
from ..environment import torch_status as status


def install_source_items(self, context):
    """The ways to install PyTorch (enum items of the preferences and the Install PyTorch operator)."""
    from ..environment import torch_install

    return [(v.id, v.label, v.description) for v in torch_install.variants()]


class ContactForecastPreferences(bpy.types.AddonPreferences):
    # Extensions are addressed by their full module name, bl_ext.<repository>.contact_forecast.
    bl_idname = ADDON_PACKAGE

    backend: bpy.props.EnumProperty(
        name="Backend", default='AUTO',
        items=[('AUTO', "Auto", "The built-in numpy engine; PyTorch where a CUDA or MPS device is chosen"),
               ('NUMPY', "numpy", "The built-in engine on the CPU: needs nothing beyond Blender"),
               ('TORCH', "PyTorch", "PyTorch on the device below (PyTorch must be installed)")])
    device: bpy.props.EnumProperty(
        name="Device", default='AUTO',
        items=[('AUTO', "Auto", "With PyTorch: CUDA, then Apple MPS, then the CPU; else the numpy engine"),
               ('CPU', "CPU", ""), ('CUDA', "CUDA", "An NVIDIA GPU (PyTorch)"),
               ('MPS', "MPS", "An Apple GPU (PyTorch)")])
    contact_weights: bpy.props.StringProperty(
        name="Contact Weights", subtype='FILE_PATH',
        description="A contact network checkpoint (.safetensors); empty: the weights shipped with the add-on")
    motion_weights: bpy.props.StringProperty(
        name="Motion Weights", subtype='FILE_PATH',
        description="A motion network checkpoint (.safetensors); empty: the weights shipped with the add-on")
    install_source: bpy.props.EnumProperty(name="Install From", items=install_source_items)
    install_path: bpy.props.StringProperty(
        name="Wheel or Folder", subtype='FILE_PATH',
        description="A torch .whl file, or a folder holding torch and the wheels it needs")
    install_status: bpy.props.StringProperty()

    def draw(self, context):
        from ..environment import torch_install

        layout = self.layout
        layout.label(text=f"Contact Forecast {status.addon_version()}")
        layout.label(text=status.torch_status(), icon='CHECKMARK')
        problem = status.torch_version_problem()
        if problem:
            layout.label(text=problem, icon='ERROR')

        box = layout.box()
        box.prop(self, "backend")
        row = box.row()
        row.enabled = status.torch_available() and self.backend != 'NUMPY'
        row.prop(self, "device")

        box = layout.box()
        box.label(text="Install PyTorch: optional, for a GPU (into the add-on's own folder, for this Python)")
        box.prop(self, "install_source")
        variant = {v.id: v for v in torch_install.variants()}.get(self.install_source)
        if variant is not None:
            box.label(text=variant.description)
        if self.install_source == 'LOCAL':
            box.prop(self, "install_path")
        row = box.row()
        online_blocked = variant is not None and variant.online and not bpy.app.online_access
        row.enabled = not online_blocked
        row.operator("contact_forecast.install_torch")
        if online_blocked:
            box.label(text="Online access is off (Preferences › System › Network): install from a local file",
                      icon='INFO')
        if self.install_status:
            box.label(text=self.install_status)

        box = layout.box()
        box.prop(self, "contact_weights")
        box.prop(self, "motion_weights")
