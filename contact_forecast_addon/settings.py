"""The forecast settings, declared once: name, type, default, range and help of each.

From this one table come the `ForecastSettings` dataclass of the Python API, the Forecast operator's
properties, the Forecast panel's properties (scene.contact_forecast) and the batch command's arguments.
A value of 0 (or "") means "the weights' or the preferences' own value" wherever the table says so.

Plain Python that imports nothing of the add-on and no bpy (bpy is passed in where properties are made),
so the batch command's argument parser uses it outside Blender.
"""
from __future__ import annotations

import argparse
import dataclasses
import numbers
from dataclasses import dataclass

AUTO = "AUTO"
FEET_MODES = ("AUTO", "ALWAYS", "NEVER", "GROUND")      # the contact cleanup's modes (solve/contact_modes.py)
HAND_MODES = ("AUTO", "ALWAYS", "NEVER")
DEVICES = ("auto", "cpu", "cuda", "mps")
BACKENDS = ("auto", "numpy", "torch")


@dataclass(frozen=True)
class Setting:
    """One forecast setting. `kind` is bool, int, float or str; `panel` says whether the Forecast panel
    stores it (else the panel leaves it to the API's default); `flag` is the batch command's option
    (None: not an option); `ui` picks a special panel widget: "collection" (a collection picker whose
    name is the value) or "joint" (a list of the model's joints where "" is "All Joints")."""
    name: str
    kind: type
    default: object
    label: str
    help: str
    minimum: float | None = None
    maximum: float | None = None
    panel: bool = True
    flag: str | None = None
    choices: tuple = ()
    file_path: bool = False
    ui: str = ""
    metavar: str | None = None


SETTINGS = (
    Setting("joint_map", str, AUTO, "Joint Map",
            "Which bone is which model joint: AUTO (detected from the bone names), a preset id or a JSON file",
            panel=False, flag="--joint-map", metavar="PRESET|FILE.json"),
    Setting("contact_distance", float, 0.0, "Contact Distance",
            "A joint this close to the scene (metres) is in contact; 0: the weights' own (0.3 m for the "
            "shipped ones)", minimum=0.0, maximum=2.0, flag="--contact-distance", metavar="METRES"),
    Setting("frames", int, 0, "Frames to Key",
            "How many of the forecast frames (at the model's 30 fps) to key; 0: all of them",
            minimum=0, maximum=600, flag="--forecast-frames", metavar="N"),
    Setting("extend", bool, False, "Extend",
            "Forecast further than the networks' two seconds, to Extend To: each block's forecast is the next "
            "block's past, the seams joined", panel=False, flag="--extend"),
    Setting("extend_to", float, 6.0, "Extend To",
            "How far Extend forecasts (seconds after the current frame)", minimum=2.0, maximum=20.0,
            flag="--extend-to", metavar="SECONDS"),
    Setting("contact_cleanup", bool, True, "Contact Cleanup",
            "Pin feet and hands in contact to their contact points (two-bone IK), as the feet and hands "
            "modes say, and raise feet that would sink below the scene", flag="--contact-cleanup"),
    Setting("feet_contact", str, "AUTO", "Feet",
            "When the cleanup pins a foot: AUTO (the network's contacts, while the foot is within the cleanup "
            "distance of its contact point), ALWAYS (within the cleanup distance of any surface), NEVER, or "
            "GROUND (upward surfaces within 0.35 m of the height the foot stood on: a step, not a table top)",
            flag="--feet-contact", choices=FEET_MODES),
    Setting("hands_contact", str, "AUTO", "Hands",
            "When the cleanup pins a hand: AUTO (the network's contacts, while the hand is within the cleanup "
            "distance of its contact point), ALWAYS (within the cleanup distance of any surface) or NEVER",
            flag="--hands-contact", choices=HAND_MODES),
    Setting("cleanup_distance", float, 0.05, "Cleanup Distance",
            "How close (metres) a foot or hand must come to a surface to be pinned; apart from the network's "
            "contact distance, which counts a swinging foot near the floor as a contact",
            minimum=0.0, maximum=1.0, flag="--cleanup-distance", metavar="METRES"),
    Setting("blend_frames", int, 8, "Blend Frames",
            "Model frames over which the forecast eases out of the last observed pose",
            minimum=0, maximum=60, panel=False, flag="--blend-frames", metavar="N"),
    Setting("backend", str, "", "Backend",
            "What runs the networks: auto (the built-in numpy engine, PyTorch for a GPU device), numpy or "
            "torch (PyTorch installed); empty: the add-on's preferences",
            panel=False, flag="--backend", choices=BACKENDS),
    Setting("device", str, "", "Device",
            "Where PyTorch runs the networks: auto, cpu, cuda or mps (the numpy engine runs on the CPU); "
            "empty: the add-on's preferences", panel=False, flag="--device", choices=DEVICES),
    Setting("contact_weights", str, "", "Contact Weights",
            "Contact network weights (.safetensors); empty: the preferences' file, else the shipped weights",
            panel=False, flag="--contact-weights", file_path=True, metavar="FILE"),
    Setting("motion_weights", str, "", "Motion Weights",
            "Motion network weights (.safetensors); empty: the preferences' file, else the shipped weights",
            panel=False, flag="--motion-weights", file_path=True, metavar="FILE"),
    Setting("include_collection", str, "", "Include",
            "Sample only this collection's objects (empty: every visible mesh but the character)",
            flag="--include-collection", ui="collection", metavar="NAME"),
    Setting("exclude_collection", str, "", "Exclude", "Never sample this collection's objects",
            flag="--exclude-collection", ui="collection", metavar="NAME"),
    Setting("seed", int, 0, "Seed", "The same scene, rig and seed give the same keys",
            panel=False, flag="--seed"),
    Setting("contact_empties", bool, True, "Contact Empties",
            "An empty per joint in contact, keyed at its contact points (hidden while not in contact)",
            flag="--contact-empties"),
    Setting("contact_preview", bool, True, "Contact Map Preview",
            "The sampled scene points as an object of their own, coloured by the predicted contact values "
            "of the frame shown (renders without the add-on)", flag="--contact-preview"),
    Setting("preview_joint", str, "", "Preview Joint",
            "The model joint whose contact map the preview shows (e.g. left_foot); empty: the largest over "
            "all joints", flag="--preview-joint", ui="joint", metavar="JOINT"),
    Setting("motion_paths", bool, True, "Motion Paths",
            "Blender's motion paths of the root, the feet and the hands over the forecast; Clear and Apply "
            "bring back the rig's own paths and selection", flag="--motion-paths"),
)

BY_NAME = {s.name: s for s in SETTINGS}


def _dataclass():
    fields = [(s.name, s.kind, dataclasses.field(default=s.default)) for s in SETTINGS]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    cls = dataclasses.make_dataclass("ForecastSettings", fields, namespace={"to_dict": to_dict})
    cls.__doc__ = "Everything a forecast can be told (see settings.SETTINGS for each one's meaning):\n" + "\n".join(
        f"    {s.name} ({s.kind.__name__}, default {s.default!r}): {s.help}" for s in SETTINGS)
    cls.__module__ = __name__
    return cls


ForecastSettings = _dataclass()


def settings_problem(values) -> str:
    """What is wrong with a ForecastSettings' values, as a sentence ("" when nothing): each number of
    the right kind, finite and within its range."""
    for s in SETTINGS:
        value = getattr(values, s.name)
        if s.kind in (int, float):
            ok_kind = isinstance(value, numbers.Real) and not isinstance(value, bool)
            if s.kind is int:
                ok_kind = ok_kind and float(value) == int(value)
            if not ok_kind or value != value or value in (float("inf"), float("-inf")):
                return f"{s.label} must be a finite {'whole ' if s.kind is int else ''}number (got {value!r})"
            if (s.minimum is not None and value < s.minimum) or (s.maximum is not None and value > s.maximum):
                return f"{s.label} must be from {s.minimum:g} to {s.maximum:g} (got {value!r})"
        elif not isinstance(value, s.kind):
            return f"{s.label} must be {'true or false' if s.kind is bool else 'a string'} (got {value!r})"
        elif s.choices and value not in s.choices and value != "":
            return f"{s.label} must be one of {', '.join(s.choices)} (got {value!r})"
    return ""


# -- Blender properties ----------------------------------------------------------------------------------------

def blender_property(bpy, setting: Setting, for_panel: bool, joint_items=None):
    """The bpy.props property of one setting: on the panel (for_panel) collections are pickers and the
    preview joint a list (`joint_items`, fixed enum items); on the operator every setting is plain."""
    props = bpy.props
    common = {"name": setting.label, "description": setting.help}
    if for_panel and setting.ui == "collection":
        return props.PointerProperty(type=bpy.types.Collection, **common)
    if for_panel and setting.ui == "joint":
        return props.EnumProperty(items=joint_items, **common)
    if setting.choices and setting.default in setting.choices:
        return props.EnumProperty(items=[(c, c.title(), "") for c in setting.choices], default=setting.default,
                                  **common)
    if setting.kind is bool:
        return props.BoolProperty(default=setting.default, **common)
    if setting.kind is int:
        return props.IntProperty(default=setting.default, **_limits(setting), **common)
    if setting.kind is float:
        return props.FloatProperty(default=setting.default, precision=3, **_limits(setting), **common)
    if setting.file_path:
        return props.StringProperty(default=setting.default, subtype='FILE_PATH', **common)
    return props.StringProperty(default=setting.default, **common)


def _limits(setting: Setting) -> dict:
    out = {}
    if setting.minimum is not None:
        out["min"] = setting.minimum
    if setting.maximum is not None:
        out["max"] = setting.maximum
    return out


# -- the batch command --------------------------------------------------------------------------------------------

def add_arguments(parser) -> None:
    """One argparse option per setting with a flag; a value not given stays None (the API's default).
    On/off settings get --NAME and --no-NAME."""
    for s in SETTINGS:
        if s.flag is None:
            continue
        default = "" if s.default in ("", None) else f" (default: {s.default})"
        if s.kind is bool:
            parser.add_argument(s.flag, dest=s.name, action="store_const", const=True,
                                help=f"{s.help}{' (the default)' if s.default else ''}")
            parser.add_argument("--no-" + s.flag[2:], dest=s.name, action="store_const", const=False,
                                help=f"the opposite of {s.flag}")
            continue
        kind = str.lower if s.choices else s.kind
        parser.add_argument(s.flag, dest=s.name, type=_ranged(s, kind), choices=s.choices or None,
                            metavar=s.metavar, help=s.help + default)


def _ranged(setting: Setting, kind):
    def parse(text):
        value = kind(text)              # a ValueError: argparse says "invalid <type> value"
        low, high = setting.minimum, setting.maximum
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{text!r} is outside {low:g} to {high:g}")
        return value
    parse.__name__ = kind.__name__      # argparse names the type in its error message
    return parse


def from_arguments(options) -> dict:
    """The settings an argparse namespace (from add_arguments) gives: only those given."""
    return {s.name: getattr(options, s.name) for s in SETTINGS
            if s.flag is not None and getattr(options, s.name, None) is not None}
