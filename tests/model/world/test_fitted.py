"""Scenes fitted around motion: hand-made stick bodies standing, stepping onto a box, sitting, leaning on
a wall get the surface they rest on and nothing through them; real CMU clips (skipped without
../shared/data/cmu) get a support under their resting feet, a seat under a sitting pelvis, and no joint
inside a fitted box."""
from __future__ import annotations

import numpy as np
import pytest

from model.data import cmu as cmu_data
from model.data.sequence_io import MotionSequence
from model.skeleton import SMPLX22
from model.world import fitted
from model.world.fitted_room import MIN_PIECE, fitted_pieces, fitted_sequence, supported_runs, swept_rects
from model.world.scenes import CEILING, FLOOR, points_in_boxes, surface_height

J = SMPLX22.index
# A 1.7 m stick body facing +x, left towards +y, standing on the floor (pelvis 0.95 m).
STAND = {"pelvis": (0, 0, 0.95), "left_hip": (0, 0.09, 0.88), "right_hip": (0, -0.09, 0.88),
         "spine1": (0, 0, 1.05), "spine2": (0, 0, 1.18), "spine3": (0, 0, 1.3), "neck": (0, 0, 1.5),
         "left_collar": (0, 0.08, 1.45), "right_collar": (0, -0.08, 1.45), "head": (0, 0, 1.62),
         "left_shoulder": (0, 0.18, 1.42), "right_shoulder": (0, -0.18, 1.42), "left_elbow": (0, 0.2, 1.15),
         "right_elbow": (0, -0.2, 1.15), "left_wrist": (0, 0.2, 0.9), "right_wrist": (0, -0.2, 0.9)}
UPPER = [n for n in STAND if "hip" not in n]


def pose(pelvis, left_ball, right_ball, knee_forward=0.0, **moved) -> np.ndarray:
    """[22, 3]: the stick body with its pelvis at `pelvis`, each foot's ball joint at the given point
    (ankle 8 cm up and 12 cm behind), knees halfway (pushed forward by knee_forward); `moved` sets joints."""
    x = np.zeros((22, 3))
    shift = np.asarray(pelvis, float) - STAND["pelvis"]
    for name, p in STAND.items():
        x[J(name)] = np.asarray(p, float) + shift
    for side, ball in (("left", left_ball), ("right", right_ball)):
        ball = np.asarray(ball, float)
        x[J(f"{side}_foot")], x[J(f"{side}_ankle")] = ball, ball + (-0.12, 0, 0.08)
        x[J(f"{side}_knee")] = (x[J(f"{side}_hip")] + x[J(f"{side}_ankle")]) / 2 + (knee_forward, 0, 0)
    for name, p in moved.items():
        x[J(name)] = p
    return x


def sequence(frames) -> MotionSequence:
    return MotionSequence(joints=np.stack(frames), scene_points=np.zeros((1, 3)), skeleton="smplx22", fps=30.0,
                          scene_id="stick", name="stick")


def ease(a, b, n):
    """n points from a to b (inclusive), smooth at both ends."""
    u = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n))
    return np.asarray(a, float) + u[:, None] * (np.asarray(b, float) - np.asarray(a, float))


def standing(n=45, at=(0.0, 0.0)):
    x, y = at
    return [pose((x, y, 0.95), (x + 0.12, y + 0.1, 0), (x + 0.12, y - 0.1, 0))] * n


def step_onto_box(height=0.3):
    """Stand, right foot up onto a box 0.45-1.0 m ahead, then the left foot, stand on it."""
    frames = standing(30)
    up = (0.62, -0.1, height)
    for k, p in enumerate(ease((0.12, -0.1, 0), up, 20)):
        p = p + (0, 0, 0.15 * np.sin(np.pi * k / 19))                  # the swing foot clears the edge
        frames.append(pose((0.25 * k / 19, 0, 0.95 + 0.05 * k / 19), (0.12, 0.1, 0), p))
    frames += [pose((0.25, 0, 1.0), (0.12, 0.1, 0), up)] * 20
    for k, p in enumerate(ease((0.12, 0.1, 0), (0.62, 0.1, height), 20)):
        p = p + (0, 0, 0.15 * np.sin(np.pi * k / 19))
        frames.append(pose((0.25 + 0.25 * k / 19, 0, 1.0 + (height - 0.05) * k / 19), p, up))
    return sequence(frames + [pose((0.5, 0, 0.95 + height), (0.62, 0.1, height), up)] * 30)


def sit_on_seat(height=0.45):
    """Stand in front of a seat at x < 0, lower onto it (hips 8.5 cm above it), stay."""
    seated = pose((-0.05, 0, height + 0.155), (0.45, 0.1, 0), (0.45, -0.1, 0), knee_forward=0.3)
    seated[[J("left_hip"), J("right_hip")], 2] = height + 0.085
    seated[[J("left_knee"), J("right_knee")], :] = [(0.33, 0.1, height + 0.08), (0.33, -0.1, height + 0.08)]
    stand = pose((0.25, 0, 0.95), (0.45, 0.1, 0), (0.45, -0.1, 0))
    frames = [stand] * 30 + list(stand + ease(0, 1, 25)[:, None] * (seated - stand)) + [seated] * 60
    return sequence(frames)


def hand_on_wall():
    """Stand, reach out sideways (-y) to a wall, hold the hand there for 1.5 s, lower it."""
    rest = pose((0, 0, 0.95), (0.12, 0.1, 0), (0.12, -0.1, 0))
    reach = pose((0, 0, 0.95), (0.12, 0.1, 0), (0.12, -0.1, 0), right_elbow=(0, -0.42, 1.38),
                 right_wrist=(0, -0.66, 1.35))
    frames = [rest] * 20 + list(rest + ease(0, 1, 20)[:, None] * (reach - rest)) + [reach] * 45
    return sequence(frames + list(reach + ease(0, 1, 20)[:, None] * (rest - reach)))


def joints_inside(seq, fit):
    """[F, 22] bool: a joint more than 1 cm inside a fitted box (the floor slab aside), not at a contact."""
    boxes = fit.boxes[fit.kinds != FLOOR]
    return points_in_boxes(seq.joints.astype(float), boxes, margin=fitted.PENETRATION) & (fit.contact < 0)


def gt_stance(joints, fps=30.0):
    """[F, 2] the issue's ground-truth stance: both foot joints slower than 0.1 m/s for 3+ frames."""
    v = np.linalg.norm(np.gradient(joints[:, fitted.FEET], axis=0), axis=-1).max(-1) * fps < 0.1
    out = np.zeros_like(v)
    for side in range(2):
        for a, b in fitted.true_runs(v[:, side]):
            out[a:b, side] = b - a >= 3
    return out


def support_gap(joints, fit):
    """[S] over stance frames: height of the lowest foot joint above the highest top under it (tops up to
    2 cm above it count), and its distance to the nearest fitted box."""
    feet = fitted.sole(joints.astype(float))[gt_stance(joints)]
    tops = fit.boxes[fit.kinds != CEILING]            # a foot may stand on a seat, a table, a wall's top
    under = surface_height(tops, feet[:, :2], feet[:, 2] + 0.02 - 0.05)       # tops up to 2 cm above the foot
    return feet[:, 2] - under, fitted.box_distance(feet, fit.boxes)


def test_a_standing_body_stands_on_the_floor_alone():
    seq = sequence(standing())
    out, fit = fitted_sequence(seq, 0)
    assert fit.supports.boxes == [] and not joints_inside(seq, fit).any()
    gap, _ = support_gap(seq.joints, fit)
    assert len(gap) == 2 * 45 and np.abs(gap).max() < 1e-6
    assert (out.contact_joint_point[:, J("left_foot")] >= 0).all() and (out.contact_joint_point[:, J("head")] < 0).all()
    hit = out.scene_points[out.contact_joint_point[:, J("right_foot")]]
    assert np.linalg.norm(hit - seq.joints[:, J("right_foot")], axis=-1).max() <= 0.05
    assert np.abs(hit[:, 2]).max() < 1e-6


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_step_up_gets_a_box_at_the_height_of_the_feet_and_nothing_through_the_swing(seed):
    seq = step_onto_box(0.3)
    out, fit = fitted_sequence(seq, seed)
    steps = [b for b, r in zip(fit.supports.boxes, fit.supports.roles) if r == "step"]
    assert len(steps) == 1 and abs(steps[0][5] - 0.3) < 1e-6
    lo, hi = steps[0][:3], steps[0][3:]
    assert lo[0] <= 0.62 - 0.12 and hi[0] >= 0.62 and lo[1] <= -0.1 and hi[1] >= 0.1     # under both feet
    assert not joints_inside(seq, fit).any()
    gap, dist = support_gap(seq.joints, fit)
    assert np.abs(gap).max() <= 0.02 and dist.max() <= 0.02
    on_box = out.contact_joint_point[-30:, J("left_foot")]
    assert (on_box >= 0).all() and np.allclose(out.scene_points[on_box, 2], 0.3)


def test_step_boxes_differ_between_seeds():
    sizes = {tuple(np.round(fitted_sequence(step_onto_box(), k)[1].supports.boxes[0], 2)) for k in range(3)}
    assert len(sizes) == 3


def test_a_sitting_pelvis_gets_a_seat_under_it_and_touches_it():
    seq = sit_on_seat(0.45)
    assert fitted.sitting(seq.joints, 30).sum() == 61
    out, fit = fitted_sequence(seq, 0)
    seats = [b for b, r in zip(fit.supports.boxes, fit.supports.roles) if r == "seat"]
    assert len(seats) == 1 and abs(seats[0][5] - 0.45) < 1e-6
    assert seats[0][0] <= -0.05 <= seats[0][3] and seats[0][1] <= 0 <= seats[0][4]
    assert not joints_inside(seq, fit).any()
    touched = out.contact_joint_point[-60:, J("pelvis")]
    assert (touched >= 0).all() and np.allclose(out.scene_points[touched, 2], 0.45)


def test_a_hand_held_out_still_gets_a_wall_face_in_reach():
    seq = hand_on_wall()
    out, fit = fitted_sequence(seq, 0)
    walls = [b for b, r in zip(fit.supports.boxes, fit.supports.roles) if r == "wall"]
    assert len(walls) == 1 and abs(walls[0][4] - (-0.66 - fitted.HAND_GAP)) < 1e-6        # its face at y, facing +y
    assert walls[0][2] <= 1.35 <= walls[0][5] and not joints_inside(seq, fit).any()
    held = out.contact_joint_point[45:80, J("right_wrist")]
    assert (held >= 0).all() and (out.contact_joint_point[:15, J("right_wrist")] < 0).all()
    assert np.linalg.norm(out.scene_points[held] - seq.joints[45:80, J("right_wrist")], axis=-1).max() <= 0.05


def test_walls_and_furniture_keep_clear_of_the_swept_area():
    seq = step_onto_box(0.3)
    for k in range(3):
        _, fit = fitted_sequence(seq, k)
        others = fit.boxes[[r in ("room wall", "furniture") for r in fit.roles]]
        body = seq.joints.reshape(-1, 3).astype(float)
        near = np.maximum(np.maximum(others[:, None, :2] - body[None, :, :2], body[None, :, :2] - others[:, None, 3:5]),
                          0.0)
        assert np.linalg.norm(near, axis=-1).min() >= 0.3 - 1e-6


def test_the_swept_rectangles_cover_every_joint_with_the_margin():
    rng = np.random.default_rng(0)
    joints = rng.uniform(0, 3, (40, 22, 3))
    rects = np.array(swept_rects(joints, 0.3, np.zeros(2)))
    probe = joints.reshape(-1, 3)[:, :2] + rng.normal(0, 1, (880, 2)) * 0.29 / np.sqrt(2) / 3
    inside = ((probe[:, None, 0] >= rects[:, 0]) & (probe[:, None, 0] <= rects[:, 2])
              & (probe[:, None, 1] >= rects[:, 1]) & (probe[:, None, 1] <= rects[:, 3])).any(1)
    assert inside.all()


REAL = ("01_02", "01_06", "01_07", "03_03", "60_01")
SITTING = ("01_06", "01_07")


@pytest.fixture(scope="module")
def real_fits():
    """clip -> (the clip, its pieces in fitted scene 0, the scene)."""
    from blender_env import REPO_ROOT

    cmu = REPO_ROOT.parent / "shared" / "data" / "cmu"
    if not (cmu / "INDEX.md").exists():
        pytest.skip(f"no CMU clips at {cmu} (they live outside the repository, in the shared data folder)")
    doc = cmu_data.read_split()
    out = {}
    for clip in REAL:
        seq = cmu_data.load_clip(cmu, clip, doc["clips"][clip])
        out[clip] = (seq, *fitted_pieces(seq, 0))
    return out


@pytest.mark.parametrize("clip", REAL)
def test_real_clips_hold_no_joint_inside_a_fitted_box(real_fits, clip):
    seq, _, fit = real_fits[clip]
    assert fit.supports.boxes and joints_inside(seq, fit).sum() == 0
    # The floor is the clip's own (z = 0, model/data/mocap.py): only a moving foot dips under it, rarely.
    under = (seq.joints[..., 2] < -fitted.PENETRATION) & (fit.contact < 0)
    assert set(np.nonzero(under)[1]) <= set(fitted.FEET.ravel()) and under.sum() <= 0.01 * 4 * seq.frames


@pytest.mark.parametrize("clip", REAL)
def test_every_stance_foot_of_a_fitted_piece_rests_on_a_fitted_surface(real_fits, clip):
    seq, pieces, fit = real_fits[clip]
    # Some rests contradict the others (one foot at one spot 4-5 cm higher on another visit, a dancer's
    # foot paused a few cm over the floor where the other foot slides): no box fits both, and the
    # stretch is cut out of the fitted clip. What stays is most of it (97 % of the training clips' frames,
    # 76 % of 01_06's, the worst), in pieces of a window or more.
    assert sum(p.frames for p in pieces) >= 0.7 * seq.frames and all(p.frames >= MIN_PIECE for p in pieces)
    for piece in pieces:
        gap, dist = support_gap(piece.joints, fit)
        assert len(gap) > 0 and dist.max() <= 0.02
        assert np.all(gap > -0.02) and np.all(np.abs(gap) <= 0.02)          # always something under
        assert np.array_equal(piece.solid_boxes, fit.boxes.astype(np.float32))


def test_a_rest_no_surface_fits_is_cut_out_and_the_rest_kept():
    """Stand 4 s, a foot held still 5 cm over the floor for 0.3 s, stand 4 s, on a floor alone: two
    pieces, each without the hovering foot; none when a piece must be longer than either."""
    hover = pose((0, 0, 0.95), (0.12, 0.1, 0.05), (0.12, -0.1, 0))
    seq = sequence(standing(120) + [hover] * 9 + standing(120))
    floor = np.array([[-5, -5, -0.1, 5, 5, 0.0]])
    runs = supported_runs(seq.joints, 30.0, floor)
    assert len(runs) == 2 and runs[0][0] == 0 and runs[-1][1] == seq.frames
    kept = np.zeros(seq.frames, bool)
    for a, b in runs:
        kept[a:b] = True
    assert all(b - a >= MIN_PIECE for a, b in runs) and not kept[121:128].any() and kept.sum() >= 230
    assert supported_runs(seq.joints, 30.0, floor, min_frames=200) == []


@pytest.mark.parametrize("clip", SITTING)
def test_real_sitting_pelvises_have_a_seat_under_them(real_fits, clip):
    seq, _, fit = real_fits[clip]
    sit = fitted.sitting(seq.joints, 30)
    assert sit.any()
    pelvis = seq.joints[sit, J("pelvis")].astype(float)
    tops = surface_height(fit.boxes[fit.kinds != FLOOR], pelvis[:, :2], pelvis[:, 2] - 0.05)
    assert np.all((pelvis[:, 2] - tops >= 0.05) & (pelvis[:, 2] - tops <= 0.25))
    assert np.mean(fit.contact[sit, J("pelvis")] >= 0) > 0.9
