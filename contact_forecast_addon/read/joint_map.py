"""Which joint map a rig object gets: detected from its bone names, a preset, or a JSON file, bound to
its bones and checked on its current pose (the numpy side is rig/joint_maps.py and rig/bone_names.py)."""
from __future__ import annotations

import os

from ..errors import ForecastError
from ..rig import joint_maps
from ..settings import AUTO
from .past import matrices, rig_arrays

_MAP_DESCRIPTIONS: dict = {}


def resolve_joint_map(obj, choice: str = AUTO, rig=None) -> joint_maps.ResolvedJointMap:
    """The joint map of `obj` for a choice ("AUTO", a preset id or a JSON path), checked on its current pose
    (any pose: a rest with every bone along one axis is fine)."""
    rig = rig if rig is not None else rig_arrays(obj)
    name = repr(obj.name)
    if not choice or choice == AUTO:
        spec, found = joint_maps.detect_joint_map(rig)
        if len(found) < 10:
            raise ForecastError(
                f"Armature {name}: its bone names match no joint map preset (best: {spec.name}, "
                f"{len(found)} of 22 joints). Choose a joint map file (JSON) that names its bones; "
                f"the presets are {', '.join(s.name for s in joint_maps.presets())}")
    elif choice == "FILE":
        raise ForecastError("Choose the joint map file (JSON) in the Forecast panel, or another joint map")
    elif choice.lower().endswith(".json") or os.sep in choice or "/" in choice:
        import bpy

        spec = joint_maps.read_joint_map_file(bpy.path.abspath(choice))
    else:
        spec = joint_maps.preset(choice)
    resolved = joint_maps.bind_joint_map(spec, rig, f"armature {name}")
    posed = rig.extend_pose(matrices(obj.pose.bones, "matrix", rig.real_count))[:, :3, 3]
    resolved.warnings.extend(joint_maps.validate_pose(resolved, resolved.joints_from_heads(posed), f"armature {name}"))
    return resolved


def describe_joint_map(obj, choice: str = AUTO) -> tuple[bool, str]:
    """(usable, one line) about the joint map `choice` gives `obj`, for the panel (cached per rig)."""
    if obj is None or obj.type != 'ARMATURE':
        return False, "Choose an armature"
    key = (obj.name, hash(tuple(b.name for b in obj.data.bones)), choice)
    if key not in _MAP_DESCRIPTIONS:
        try:
            m = resolve_joint_map(obj, choice)
        except ForecastError as e:
            _MAP_DESCRIPTIONS[key] = (False, str(e))
        except Exception as e:      # the panel draws this on every redraw: it never raises
            _MAP_DESCRIPTIONS[key] = (False, f"The joint map cannot be used: {e}")
        else:
            extra = f", {len(m.interpolated)} interpolated" if m.interpolated else ""
            _MAP_DESCRIPTIONS[key] = (True, f"{m.spec.name}: {len(m.bones)} joints mapped{extra}")
        if len(_MAP_DESCRIPTIONS) > 64:
            _MAP_DESCRIPTIONS.pop(next(iter(_MAP_DESCRIPTIONS)))
    return _MAP_DESCRIPTIONS[key]
