"""The demo character's body (contact_forecast_addon/dev/mannequin.py): closed, outward-facing
capsules, one per bone, shaped around the bone they belong to."""
import numpy as np

from contact_forecast_addon.dev.demo_scene import bone_tails
from contact_forecast_addon.dev.mannequin import capsule_arrays, mannequin_mesh_arrays, part_shape
from model.skeleton import SMPLX22
from model.world.demo_world import demo_world


def enclosed_volume(verts, faces) -> float:
    """Signed volume of a closed mesh (positive when its faces point outward)."""
    total = 0.0
    for face in faces:
        p = verts[face]
        total += sum(np.dot(p[0], np.cross(p[i], p[i + 1])) for i in range(1, len(p) - 1)) / 6
    return total


def test_a_capsule_is_closed_and_faces_outward_with_the_volume_of_a_capsule():
    verts, faces = capsule_arrays(np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.1, 0.1, np.array([1.0, 0.0, 0.0]))
    edges = {}
    for face in faces:
        for a, b in zip(face, face[1:] + face[:1]):
            edges[(a, b)] = edges.get((a, b), 0) + 1
    assert all(edges.get((b, a)) == 1 for a, b in edges)            # every edge shared, opposite ways
    exact = np.pi * 0.1 ** 2 * 1.0 + 4 / 3 * np.pi * 0.1 ** 3
    assert 0.9 * exact < enclosed_volume(verts, faces) < exact


def test_a_torso_capsule_is_wider_across_than_deep():
    verts, _ = capsule_arrays(np.zeros(3), np.array([0.0, 0.0, 0.3]), 0.1, 0.1, np.array([1.0, 0.0, 0.0]),
                              width=1.4, depth=0.8)
    assert np.isclose(np.ptp(verts[:, 0]), 0.28) and np.isclose(np.ptp(verts[:, 1]), 0.16, atol=0.005)


def test_the_body_has_a_part_around_every_bone():
    heads = demo_world(0).joints[0]
    tails = bone_tails(heads)
    lateral = heads[SMPLX22.index("left_hip")] - heads[SMPLX22.index("right_hip")]
    verts, faces, owner = mannequin_mesh_arrays(heads, tails, SMPLX22.joints, lateral)
    assert set(owner) == set(range(len(SMPLX22.joints)))
    assert max(max(f) for f in faces) == len(verts) - 1
    for b, name in enumerate(SMPLX22.joints):
        ra, rb, width, depth, fa, fb = part_shape(name)
        mid = heads[b] + 0.5 * (fa + fb) * (tails[b] - heads[b])
        reach = np.linalg.norm(verts[owner == b] - mid, axis=1).max()
        half_length = 0.5 * (fb - fa) * np.linalg.norm(tails[b] - heads[b])
        assert reach <= half_length + max(ra, rb) * max(width, depth, 1) + 1e-9
