"""The contact-map preview: the sampled scene points as an object of their own, coloured by the
predicted contact value of the frame being viewed.

What is stored, in the preview's own mesh (the user's meshes are never touched): one vertex per sampled
scene point and one float attribute per forecast frame, `contact_map_<frame>` (POINT domain). A
Geometry Nodes modifier picks the attribute of the scene frame (Scene Time, rounded and clamped to the
forecast's frames, turned into the attribute's name), stores it as `contact` and, through a colour ramp,
as the colour attribute `contact_color` (FLOAT_COLOR, POINT), and turns the vertices into points. So the
preview follows the frame when scrubbing, playing and rendering, with no Python handler and without
the add-on.

Colours: Cycles and EEVEE read `contact_color` in the points' material (emission: readable under any
light). Workbench and the Solid viewport show a material's viewport colour only, and a point cloud
takes one material, so the points are split by contact value into BINS point clouds (one instance
each), each with a material whose viewport colour is the ramp at the bin's centre.

The colour and frame math is numpy (`ramp_colours`, `frame_values`); bpy is imported in the functions
that build the object.
"""
from __future__ import annotations

import numpy as np

from ..blender_data.held_previews import PREVIEW_MODIFIER, PREVIEW_TAG

ATTRIBUTE_PREFIX = "contact_map_"       # + the scene frame: the contact values of that frame
VALUE = "contact"                       # the evaluated preview's contact value of the frame shown
COLOR = "contact_color"                 # the evaluated preview's colour (POINT domain)
SCENE_POINT = "scene_point"             # the evaluated points' index among the sampled scene points
BINS = 10                               # Workbench colour steps

# The colour ramp (contact value → colour), in sRGB as one picks colours: indigo for no contact,
# through blue, green and amber, to red for touching.
RAMP_SRGB = ((0.00, (0.18, 0.08, 0.30)),
             (0.25, (0.15, 0.50, 0.95)),
             (0.50, (0.30, 0.88, 0.45)),
             (0.75, (0.98, 0.75, 0.15)),
             (1.00, (0.85, 0.12, 0.05)))


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


RAMP_POSITIONS = np.array([p for p, _ in RAMP_SRGB])
RAMP_LINEAR = srgb_to_linear(np.array([c for _, c in RAMP_SRGB]))      # [S, 3] Blender's colour space


def ramp_colours(values: np.ndarray) -> np.ndarray:
    """Contact values [...] (clamped to 0..1) → linear RGBA [..., 4], as the preview's colour ramp
    (linear interpolation between the stops) computes them."""
    v = np.clip(np.asarray(values, np.float64), 0.0, 1.0)
    rgb = np.stack([np.interp(v, RAMP_POSITIONS, RAMP_LINEAR[:, i]) for i in range(3)], -1)
    return np.concatenate([rgb, np.ones(v.shape + (1,))], -1)


def value_bins(values: np.ndarray, bins: int = BINS) -> np.ndarray:
    """The Workbench colour step [...] (0..bins-1) of contact values [...], in float32 as the node
    tree computes it (so values on a step's edge fall on the same side)."""
    v = np.clip(np.asarray(values, np.float32), 0.0, 1.0)
    return np.clip(np.floor(v * np.float32(bins)), 0, bins - 1).astype(int)


def frame_values(contact_maps: np.ndarray, joint: int | None, model_fps: float, scene_fps: float,
                 count: int) -> np.ndarray:
    """The value shown per scene frame and point [count, N]: contact_maps [T, J, N] at the model's
    frames 1..T, the nearest model frame to each scene frame 1..count; the largest over the joints,
    or one joint's."""
    from ..rig.frame_rate import resample_nearest

    maps = np.asarray(contact_maps)
    per_frame = maps.max(axis=1) if joint is None else maps[:, joint]
    return resample_nearest(per_frame, model_fps, scene_fps, count).astype(np.float32)


def attribute_name(frame: int) -> str:
    return f"{ATTRIBUTE_PREFIX}{int(frame)}"


# -- bpy -----------------------------------------------------------------------------------------------------

def create_contact_preview(obj, collection, points: np.ndarray, frames: np.ndarray, values: np.ndarray,
                           radius: float, label: str) -> list:
    """Make the contact-map preview of the forecast on armature `obj`, linked into `collection`.

    points [N, 3] world space, scene units; frames [K] scene frames; values [K, N] the contact value
    shown at each; radius: the points' radius (scene units); label: what the values are (e.g. "all
    joints"). Returns every ID made (to be owned): object, mesh, node group, materials.
    """
    import bpy

    frames = np.asarray(frames).astype(int)
    name = f"{obj.name} contact map"
    made = []                               # removed again if anything fails: nothing half-made stays
    try:
        mesh = bpy.data.meshes.new(name)
        made.append(mesh)
        mesh.vertices.add(len(points))
        mesh.vertices.foreach_set("co", np.asarray(points, np.float32).ravel())
        for f, v in zip(frames, np.asarray(values, np.float32)):
            attr = mesh.attributes.new(attribute_name(f), 'FLOAT', 'POINT')
            attr.data.foreach_set("value", v)
        mesh.update()
        preview = bpy.data.objects.new(name, mesh)
        made.append(preview)
        preview[PREVIEW_TAG] = label
        preview["contact_forecast_frames"] = [int(frames[0]), int(frames[-1])]
        collection.objects.link(preview)
        materials = _bin_materials(name, made)
        group = _node_group(name, int(frames[0]), int(frames[-1]), materials, radius)
        made.append(group)
        mod = preview.modifiers.new(PREVIEW_MODIFIER, 'NODES')
        mod.node_group = group
    except BaseException:
        bpy.data.batch_remove(made)
        raise
    return [preview, mesh, group, *materials]


def _bin_materials(name: str, made: list) -> list:
    """BINS materials (also appended to `made`): emission of the point's colour attribute (Cycles,
    EEVEE), and the ramp's colour at the bin's centre as the viewport colour (Workbench, Solid view)."""
    import bpy

    centres = ramp_colours((np.arange(BINS) + 0.5) / BINS)
    out = []
    for k in range(BINS):
        mat = bpy.data.materials.new(f"{name} {k / BINS:.1f}-{(k + 1) / BINS:.1f}")
        made.append(mat)
        mat.diffuse_color = tuple(centres[k])
        if mat.node_tree is None:                # 4.2-4.5; 5.0 materials always have one
            mat.use_nodes = True
        nodes, links = mat.node_tree.nodes, mat.node_tree.links
        nodes.clear()
        attr = nodes.new("ShaderNodeAttribute")
        attr.attribute_type = 'GEOMETRY'
        attr.attribute_name = COLOR
        emit = nodes.new("ShaderNodeEmission")
        out_node = nodes.new("ShaderNodeOutputMaterial")
        links.new(attr.outputs["Color"], emit.inputs["Color"])
        links.new(emit.outputs["Emission"], out_node.inputs["Surface"])
        _place(nodes, {attr: (-400, 0), emit: (-180, 0), out_node: (40, 0)})
        out.append(mat)
    return out


def _math(nodes, operation, a=None, b=None):
    node = nodes.new("ShaderNodeMath")
    node.operation = operation
    for socket, value in zip(node.inputs, (a, b)):
        if value is not None:
            socket.default_value = value
    return node


def _set_wildcard(remove_node) -> None:
    """Remove Named Attribute matching a pattern: a node property on 4.2-4.5, a menu input on 5.0."""
    if "Pattern Mode" in remove_node.inputs:
        remove_node.inputs["Pattern Mode"].default_value = 'Wildcard'
    else:
        remove_node.pattern_mode = 'WILDCARD'


def _node_group(name: str, first: int, last: int, materials: list, radius: float):
    """Mesh of scene points with contact_map_<frame> attributes → points coloured for the scene frame."""
    import bpy

    group = bpy.data.node_groups.new(name, "GeometryNodeTree")
    group.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    size = group.interface.new_socket("Radius", in_out="INPUT", socket_type="NodeSocketFloat")
    size.default_value, size.min_value = radius, 0.0
    group.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = group.nodes, group.links
    link = links.new
    inputs, output = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")

    # The attribute's name from the scene frame: "contact_map_" + str(clamp(round(frame))).
    time = nodes.new("GeometryNodeInputSceneTime")
    rounded = _math(nodes, 'ROUND')
    link(time.outputs["Frame"], rounded.inputs[0])
    clamp = _clamped(nodes, link, rounded, first, last)
    number = nodes.new("FunctionNodeValueToString")
    number.inputs["Decimals"].default_value = 0
    link(clamp.outputs[0], number.inputs["Value"])
    prefix = nodes.new("FunctionNodeInputString")
    prefix.string = ATTRIBUTE_PREFIX
    join = nodes.new("GeometryNodeStringJoin")
    # A multi-input socket lists its links newest first: link the number, then the prefix.
    link(number.outputs[0], join.inputs["Strings"])
    link(prefix.outputs[0], join.inputs["Strings"])
    frame_value = nodes.new("GeometryNodeInputNamedAttribute")
    frame_value.data_type = 'FLOAT'
    link(join.outputs[0], frame_value.inputs["Name"])

    def store(geometry_socket, attr_name, data_type, value_socket):
        node = nodes.new("GeometryNodeStoreNamedAttribute")
        node.data_type, node.domain = data_type, 'POINT'
        node.inputs["Name"].default_value = attr_name
        link(geometry_socket, node.inputs["Geometry"])
        link(value_socket, node.inputs["Value"])
        return node

    index = nodes.new("GeometryNodeInputIndex")
    stored = store(inputs.outputs["Geometry"], SCENE_POINT, 'INT', index.outputs["Index"])
    stores = [stored]
    stored = store(stored.outputs["Geometry"], VALUE, 'FLOAT', frame_value.outputs["Attribute"])
    stores.append(stored)
    ramp = nodes.new("ShaderNodeValToRGB")
    _fill_ramp(ramp.color_ramp)
    link(frame_value.outputs["Attribute"], ramp.inputs[0])
    stored = store(stored.outputs["Geometry"], COLOR, 'FLOAT_COLOR', ramp.outputs["Color"])
    stores.append(stored)
    # The per-frame attributes are not needed past this point: do not copy them into the points.
    remove = nodes.new("GeometryNodeRemoveAttribute")
    _set_wildcard(remove)
    remove.inputs["Name"].default_value = ATTRIBUTE_PREFIX + "*"
    link(stored.outputs["Geometry"], remove.inputs["Geometry"])

    # One point cloud per colour step, each with its material, each its own instance.
    value = nodes.new("GeometryNodeInputNamedAttribute")
    value.data_type = 'FLOAT'
    value.inputs["Name"].default_value = VALUE
    scaled = _math(nodes, 'MULTIPLY', None, float(BINS))
    link(value.outputs["Attribute"], scaled.inputs[0])
    floor = _math(nodes, 'FLOOR')
    link(scaled.outputs[0], floor.inputs[0])
    step = _clamped(nodes, link, floor, 0, BINS - 1)
    instances = nodes.new("GeometryNodeGeometryToInstance")
    where = _lay_out([inputs, time, rounded, clamp, number, prefix, join, frame_value, index, ramp, remove,
                      value, scaled, floor, step], y=300)
    where.update(_lay_out(stores, y=700))
    for k, mat in enumerate(materials):
        same = nodes.new("FunctionNodeCompare")
        same.data_type, same.operation = 'FLOAT', 'EQUAL'
        link(step.outputs[0], same.inputs[0])
        same.inputs[1].default_value = float(k)
        same.inputs["Epsilon"].default_value = 0.25
        points = nodes.new("GeometryNodeMeshToPoints")
        link(remove.outputs["Geometry"], points.inputs["Mesh"])
        link(same.outputs[0], points.inputs["Selection"])
        link(inputs.outputs["Radius"], points.inputs["Radius"])
        colour = nodes.new("GeometryNodeSetMaterial")
        colour.inputs["Material"].default_value = mat
        link(points.outputs["Points"], colour.inputs["Geometry"])
        link(colour.outputs["Geometry"], instances.inputs["Geometry"])
        where.update({node: (1400 + 220 * i, -200 * k) for i, node in enumerate((same, points, colour))})
    link(instances.outputs[0], output.inputs[0])
    where.update({instances: (2200, 0), output: (2420, 0)})
    _place(nodes, where)
    return group


def _clamped(nodes, link, node, lo, hi):
    clamp = nodes.new("ShaderNodeClamp")
    clamp.inputs["Min"].default_value, clamp.inputs["Max"].default_value = lo, hi
    link(node.outputs[0], clamp.inputs["Value"])
    return clamp


def _fill_ramp(color_ramp) -> None:
    color_ramp.color_mode, color_ramp.interpolation = 'RGB', 'LINEAR'
    elements = color_ramp.elements
    while len(elements) > 1:
        elements.remove(elements[-1])
    elements[0].position = float(RAMP_POSITIONS[0])
    elements[0].color = (*RAMP_LINEAR[0], 1.0)
    for position, rgb in zip(RAMP_POSITIONS[1:], RAMP_LINEAR[1:]):
        element = elements.new(float(position))
        element.color = (*rgb, 1.0)


def _lay_out(nodes, y: float) -> dict:
    """Places for nodes left to right, so the group reads in the node editor."""
    return {node: (-600 + 160 * i, y - (i % 2) * 160) for i, node in enumerate(nodes)}


def _place(nodes, where: dict) -> None:
    """Move nodes (a node → (x, y)) in one bulk write: one location at a time costs a node-tree update each."""
    at = {node.name: xy for node, xy in where.items()}
    locations = np.empty(2 * len(nodes), np.float32)
    nodes.foreach_get("location", locations)
    for i, node in enumerate(nodes):
        if node.name in at:
            locations[2 * i:2 * i + 2] = at[node.name]
    nodes.foreach_set("location", locations)
