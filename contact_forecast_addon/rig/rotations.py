"""Rotation math in numpy, vectorised over leading axes (no bpy, no mathutils).

Conventions are Blender's: column vectors (v' = R @ v); quaternions are [w, x, y, z]; an Euler
rotation is stored as angles about X, Y, Z and applied in the order its mode names
(mode "XYZ": X first, so R = Rz @ Ry @ Rx); axis-angle is [angle, x, y, z].
"""
from __future__ import annotations

import numpy as np

_AXES = {"X": 0, "Y": 1, "Z": 2}
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def normalize(v: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, eps)


def axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices [..., 3, 3] about unit axes [..., 3] by angles [...] (radians)."""
    axis = normalize(np.asarray(axis, float))
    angle = np.asarray(angle, float)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(angle), np.sin(angle)
    t = 1 - c
    return np.stack([
        np.stack([t * x * x + c, t * x * y - s * z, t * x * z + s * y], -1),
        np.stack([t * x * y + s * z, t * y * y + c, t * y * z - s * x], -1),
        np.stack([t * x * z - s * y, t * y * z + s * x, t * z * z + c], -1),
    ], -2)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest-arc rotation [..., 3, 3] that turns direction a into direction b ([..., 3] each).

    Opposite directions turn by 180° about an axis perpendicular to a.
    """
    a, b = normalize(np.asarray(a, float)), normalize(np.asarray(b, float))
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)
    angle = np.arctan2(s, c)
    # Where a and b are (anti)parallel the cross product vanishes: any perpendicular axis works.
    helper = np.where(np.abs(a[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    fallback = np.cross(a, helper)
    axis = np.where((s > 1e-9)[..., None], axis, fallback)
    return axis_angle_matrix(axis, angle)


def signed_angle_about(u: np.ndarray, v: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angle [...] turning u into v about `axis` after projecting both onto the plane ⟂ axis, and the
    smaller of the two projected lengths [...] (0 where the angle is undefined)."""
    axis = normalize(axis)
    up = u - np.sum(u * axis, -1, keepdims=True) * axis
    vp = v - np.sum(v * axis, -1, keepdims=True) * axis
    angle = np.arctan2(np.sum(np.cross(up, vp) * axis, -1), np.sum(up * vp, -1))
    return angle, np.minimum(np.linalg.norm(up, axis=-1), np.linalg.norm(vp, axis=-1))


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation closest to each 3×3 matrix (polar decomposition), dropping scale and shear."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u = u.copy()
    u[..., :, -1] *= d[..., None]
    return u @ vt


def matrix_to_quaternion(m: np.ndarray) -> np.ndarray:
    """Rotation matrices [..., 3, 3] → unit quaternions [..., 4] (w ≥ 0 not enforced)."""
    m = np.asarray(m, float)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cand = np.stack([
        np.stack([1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
        np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                  m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
        np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                  1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1]], -1),
        np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1],
                  1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1),
    ], -2)                                                     # [..., 4 candidates, 4]
    # The candidate built on the largest diagonal term is the numerically stable one.
    diag = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    return normalize(q)


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    q = normalize(np.asarray(q, float))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def continuous_quaternions(q: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """Flip signs along axis 0 (time) so each quaternion is in the hemisphere of the one before.

    q [T, ..., 4]; `previous` [..., 4] is the value before the first (the last observed key).
    """
    q = np.array(q, float)
    if not len(q):
        return q
    before = q[:1] if previous is None else np.asarray(previous, float)[None]
    dots = np.sum(q * np.concatenate([before, q[:-1]]), -1)            # each against the one before, unflipped
    if (dots == 0).any():                                              # a right angle: keep the step-by-step rule
        prev = None if previous is None else np.asarray(previous, float)
        for t in range(q.shape[0]):
            if prev is not None:
                q[t][np.sum(q[t] * prev, -1) < 0] *= -1
            prev = q[t]
        return q
    # Flipped against the flipped one before: the signs multiply along time.
    return q * np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)[..., None]


def euler_to_matrix(e: np.ndarray, order: str = "XYZ") -> np.ndarray:
    """Euler angles [..., 3] (about X, Y, Z) applied in `order` → matrices [..., 3, 3]."""
    e = np.asarray(e, float)
    eye = np.eye(3)
    m = None
    for axis_name in order:
        a = _AXES[axis_name]
        r = axis_angle_matrix(np.broadcast_to(eye[a], e.shape), e[..., a])
        m = r if m is None else r @ m
    return m


def matrix_to_euler(m: np.ndarray, order: str = "XYZ") -> np.ndarray:
    """Rotation matrices [..., 3, 3] → Euler angles [..., 3] (about X, Y, Z) for `order`."""
    i, j, k = (_AXES[a] for a in order)
    parity = 1.0 if (j - i) % 3 == 1 else -1.0              # +1 for the cyclic orders XYZ, YZX, ZXY
    m = np.asarray(m, float)
    cy = np.sqrt(m[..., i, i] ** 2 + m[..., j, i] ** 2)
    b = np.arctan2(-parity * m[..., k, i], cy)
    a = np.arctan2(parity * m[..., k, j], m[..., k, k])
    c = np.arctan2(parity * m[..., j, i], m[..., i, i])
    # Gimbal lock: the first and last rotations share an axis; put it all on the first.
    lock = cy < 1e-9
    a = np.where(lock, np.arctan2(-parity * m[..., j, k], m[..., j, j]), a)
    c = np.where(lock, 0.0, c)
    out = np.empty(m.shape[:-2] + (3,))
    out[..., i], out[..., j], out[..., k] = a, b, c
    return out


def _unwrap_to(x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return x + 2 * np.pi * np.round((ref - x) / (2 * np.pi))


def compatible_euler(e: np.ndarray, previous: np.ndarray, order: str = "XYZ") -> np.ndarray:
    """The Euler triple [..., 3] for the same rotation as `e` closest to `previous` (no flips or jumps).

    Considers both Euler solutions of each rotation and every 2π offset, like mathutils'
    Matrix.to_euler(order, compat).
    """
    i, j, k = (_AXES[a] for a in order)
    e = np.asarray(e, float)
    alt = e.copy()
    alt[..., i] += np.pi
    alt[..., j] = np.pi - e[..., j]
    alt[..., k] += np.pi
    best = None
    for cand in (e, alt):
        c = _unwrap_to(cand, previous)
        if best is None:
            best = c
        else:
            closer = np.sum(np.abs(c - previous), -1) < np.sum(np.abs(best - previous), -1)
            best = np.where(closer[..., None], c, best)
    return best


def continuous_eulers(m: np.ndarray, previous: np.ndarray, order: str = "XYZ") -> np.ndarray:
    """Rotation matrices [T, ..., 3, 3] → Euler angles [T, ..., 3], each compatible with the one before."""
    out = np.empty(m.shape[:-2] + (3,))
    prev = np.asarray(previous, float)
    for t in range(m.shape[0]):
        out[t] = compatible_euler(matrix_to_euler(m[t], order), prev, order)
        prev = out[t]
    return out


def quaternion_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """Quaternions [..., 4] → [angle, x, y, z] with a unit axis (X for the identity)."""
    q = normalize(np.asarray(q, float))
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2 * np.arctan2(s, q[..., 0])
    axis = np.where((s > 1e-12)[..., None], q[..., 1:] / np.maximum(s, 1e-12)[..., None], [1.0, 0, 0])
    return np.concatenate([angle[..., None], axis], -1)


def continuous_axis_angles(q: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Quaternions [T, ..., 4] → axis-angle [T, ..., 4] whose axis and angle change smoothly from
    `previous` [..., 4] (an axis flip is the same rotation with the angle negated)."""
    out = np.empty(q.shape)
    prev = np.asarray(previous, float)
    for t in range(q.shape[0]):
        aa = quaternion_to_axis_angle(q[t])
        flip = np.sum(aa[..., 1:] * prev[..., 1:], -1) < 0
        aa[flip] *= -1
        aa[..., 0] = _unwrap_to(aa[..., 0], prev[..., 0])
        out[t] = aa
        prev = aa
    return out
