"""What a forecast owns (blender_data/ownership.py): the user's action is never modified, Clear and
undo leave nothing behind, a second forecast replaces the first, also after saving and reopening."""
from __future__ import annotations

import numpy as np

import blender_scenes as bs


def data_counts(bpy) -> dict:
    return {name: len(getattr(bpy.data, name)) for name in
            ("actions", "objects", "meshes", "armatures", "collections", "node_groups", "materials")}

def test_the_users_action_is_never_modified_and_clear_restores_it(blender, walk):
    bpy = blender.bpy
    user = walk.animation_data.action
    before, counts = bs.fcurve_snapshot(bpy, user), data_counts(bpy)
    assert not user.use_fake_user

    bpy.ops.contact_forecast.forecast(armature=walk.name)

    shown = walk.animation_data.action
    assert shown != user and shown.name == f"{user.name} [forecast]"
    assert user.use_fake_user and bs.fcurve_snapshot(bpy, user) == before
    # the forecast action is the user's up to the current frame
    past_user = np.array([bs.evaluated_heads(bpy, walk, f) for f in (10.0, 33.5, 59.25, 60.0)])

    assert bpy.ops.contact_forecast.clear(armature=walk.name) == {'FINISHED'}

    assert walk.animation_data.action == user and not user.use_fake_user
    assert bs.fcurve_snapshot(bpy, user) == before
    assert data_counts(bpy) == counts
    assert "contact_forecast" not in walk.keys()
    bpy.ops.contact_forecast.forecast(armature=walk.name)
    past_forecast = np.array([bs.evaluated_heads(bpy, walk, f) for f in (10.0, 33.5, 59.25, 60.0)])
    assert np.abs(past_forecast - past_user).max() < 1e-5

def test_a_second_forecast_replaces_the_first(blender, walk):
    bpy = blender.bpy
    user = walk.animation_data.action
    before = bs.fcurve_snapshot(bpy, user)
    a = blender.api
    a.forecast(bpy.context, walk)
    a.forecast(bpy.context, walk, frame=50)
    forecasts = [x for x in bpy.data.actions if "contact_forecast_owner" in x]
    assert len(forecasts) == 1 and walk.animation_data.action == forecasts[0]
    assert walk["contact_forecast"]["frame"] == 50
    a.clear(bpy.context, walk)
    assert walk.animation_data.action == user and bs.fcurve_snapshot(bpy, user) == before
    assert len(bpy.data.actions) == 1

def test_clear_works_after_save_and_reopen(blender, walk, tmp_path):
    bpy = blender.bpy
    user_name = walk.animation_data.action.name
    before = bs.fcurve_snapshot(bpy, walk.animation_data.action)
    bpy.ops.contact_forecast.forecast(armature=walk.name)
    path = str(tmp_path / "shot.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)

    rig = bpy.data.objects["Hero"]
    assert rig.animation_data.action.name == f"{user_name} [forecast]"
    assert bpy.ops.contact_forecast.clear(armature="Hero") == {'FINISHED'}

    user = bpy.data.actions[user_name]
    assert rig.animation_data.action == user and not user.use_fake_user
    assert bs.fcurve_snapshot(bpy, user) == before
    assert [x.name for x in bpy.data.actions] == [user_name]

def test_undo_leaves_nothing(blender, walk):
    bpy = blender.bpy
    before, counts = bs.fcurve_snapshot(bpy, walk.animation_data.action), data_counts(bpy)
    bpy.ops.ed.undo_push(message="before the forecast")
    assert bpy.ops.contact_forecast.forecast('EXEC_DEFAULT', True, armature="Hero") == {'FINISHED'}
    assert len([x for x in bpy.data.actions if "contact_forecast_owner" in x]) == 1

    bpy.ops.ed.undo()

    rig = bpy.data.objects["Hero"]
    assert data_counts(bpy) == counts
    assert "contact_forecast" not in rig.keys()
    assert not rig.animation_data.action.use_fake_user
    assert bs.fcurve_snapshot(bpy, rig.animation_data.action) == before

def test_a_rig_without_animation_gets_its_forecast_removed_completely(blender, blender_scene, weights):
    bpy = blender.bpy
    bpy.context.scene.render.fps = 30
    rig = bs.build_rig(bpy)
    bs.add_floor(bpy)
    bpy.context.scene.frame_set(40)
    a = blender.api
    a.forecast(bpy.context, rig)
    assert rig.animation_data.action.name == "Hero [forecast]"
    a.clear(bpy.context, rig)
    assert rig.animation_data is None and len(bpy.data.actions) == 0


def test_clearing_a_duplicated_rig_leaves_the_originals_forecast(blender, walk):
    """Before: Clear on a copy made by Shift+D while the forecast was shown deleted the original's
    empties, preview and forecast collection (the copied record listed them), and the original still
    reported a forecast."""
    bpy = blender.bpy
    user = walk.animation_data.action
    before, counts = bs.fcurve_snapshot(bpy, user), data_counts(bpy)
    assert bpy.ops.contact_forecast.forecast(armature=walk.name, frames=30) == {'FINISHED'}
    shown, parts = walk.animation_data.action, [p for p in walk["contact_forecast"]["parts"] if p is not None]
    assert parts
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    walk.select_set(True)
    bpy.context.view_layer.objects.active = walk
    bpy.ops.object.duplicate()
    copy = bpy.context.view_layer.objects.active
    assert copy != walk and "contact_forecast" in copy.keys()

    assert bpy.ops.contact_forecast.clear(armature=copy.name) == {'FINISHED'}
    assert copy.animation_data.action == user and "contact_forecast" not in copy.keys()
    names = {n for kind in ("objects", "collections", "actions", "meshes", "materials", "node_groups")
             for n in getattr(bpy.data, kind).keys()}
    assert all(p.name in names for p in parts) and walk.animation_data.action == shown
    assert user.use_fake_user                                # still held for the original's forecast

    assert bpy.ops.contact_forecast.clear(armature=walk.name) == {'FINISHED'}
    assert walk.animation_data.action == user and not user.use_fake_user
    assert bs.fcurve_snapshot(bpy, user) == before
    data = copy.data
    bpy.data.objects.remove(copy)
    bpy.data.armatures.remove(data)
    assert data_counts(bpy) == counts


def test_two_rigs_sharing_an_action_get_its_fake_user_back_as_it_was(blender, walk):
    """Before: forecast A, forecast B, Clear A, Clear B left the shared action's fake user on (it was off)."""
    bpy = blender.bpy
    user = walk.animation_data.action
    other = bs.build_rig(bpy, name="Twin")
    other.location.x = 3.0
    other.animation_data_create()
    other.animation_data.action = user
    if getattr(user, "slots", None):                        # Blender 4.4+: the rig's slot of the action
        other.animation_data.action_slot = user.slots[0]
    assert not user.use_fake_user
    for order in ((walk, other), (other, walk)):
        assert bpy.ops.contact_forecast.forecast(armature=walk.name, frames=20) == {'FINISHED'}
        assert bpy.ops.contact_forecast.forecast(armature=other.name, frames=20) == {'FINISHED'}
        assert bpy.ops.contact_forecast.clear(armature=order[0].name) == {'FINISHED'}
        assert user.use_fake_user                        # the other forecast still holds it
        assert bpy.ops.contact_forecast.clear(armature=order[1].name) == {'FINISHED'}
        assert not user.use_fake_user
        assert walk.animation_data.action == user and other.animation_data.action == user


def test_a_deleted_rigs_forecast_is_cleared_as_orphaned_and_the_rig_can_be_purged(blender, walk, tmp_path):
    """Before: deleting the rig with its forecast shown left everything after a recursive purge (6 actions,
    7 objects with the rig, 2 meshes, a node group, 10 materials, a collection), kept by the records'
    pointers, and nothing could remove it."""
    bpy = blender.bpy
    counts = data_counts(bpy)
    assert not blender.api.has_orphaned(bpy.context)
    assert bpy.ops.contact_forecast.forecast(armature=walk.name, frames=30) == {'FINISHED'}
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    walk.select_set(True)
    bpy.context.view_layer.objects.active = walk
    bpy.ops.object.delete()
    assert blender.api.has_orphaned(bpy.context)
    path = tmp_path / "deleted.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))                   # a file saved that way
    assert blender.api.has_orphaned(bpy.context)
    assert bpy.ops.contact_forecast.clear_orphaned() == {'FINISHED'}
    assert not blender.api.has_orphaned(bpy.context)
    bpy.ops.outliner.orphans_purge(do_recursive=True)
    after = data_counts(bpy)
    # Everything is gone but the floor: the rig, its armature and its action went with the purge.
    assert after == dict(counts, actions=0, objects=counts["objects"] - 1, armatures=0)


def test_deleting_the_rig_takes_its_forecast_with_it(blender, walk):
    """Before: deleting the rig with a forecast shown left 5 actions, 5 objects, a mesh, a node group, 10
    materials and a collection until Clear Orphaned Forecasts was pressed."""
    bpy = blender.bpy
    user = walk.animation_data.action
    counts = data_counts(bpy)
    assert bpy.ops.contact_forecast.forecast(armature=walk.name, frames=30) == {'FINISHED'}
    removal = blender.submodule("contact_forecast_addon.blender_data.rig_removal")
    assert not bpy.app.timers.is_registered(removal.remove_orphaned_forecasts)   # a shown forecast is no orphan
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    walk.select_set(True)
    bpy.context.view_layer.objects.active = walk
    bpy.ops.object.delete()
    bpy.context.view_layer.update()

    assert bpy.app.timers.is_registered(removal.remove_orphaned_forecasts)
    removal.remove_orphaned_forecasts()             # what the timer runs (the bpy module has no event loop)
    bpy.app.timers.unregister(removal.remove_orphaned_forecasts)
    assert not blender.api.has_orphaned(bpy.context)
    assert not user.use_fake_user                   # the user's own action as it was
    bpy.ops.outliner.orphans_purge(do_recursive=True)
    assert data_counts(bpy) == dict(counts, actions=0, objects=counts["objects"] - 1, armatures=0)
