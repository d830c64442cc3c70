"""What the scripted oracles share: action builders, one grasp planner, one place planner and
the 2-D rotation they all turn offsets with.

Everything reads a `PrivilegedView` (`sgmp_bench.tasks.base`) and the observation's points and
mask, and returns an action of the primitive interface (primitive, point index, five params).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from sgmp_bench.primitives import PRIMITIVE_NAMES, MotionConfig, yaw_from_params
from sgmp_bench.spec import quat_to_matrix, wrap_angle
from sgmp_bench.tasks.base import PrivilegedView

POKE, GRASP, MOVE_TO, MOVE_DELTA, OPEN = (
    PRIMITIVE_NAMES.index(n) for n in ("poke", "grasp", "move_to", "move_delta", "open_gripper")
)
MOTION = MotionConfig()


# ---- geometry --------------------------------------------------------------------------------
def rotate_xy(v: np.ndarray, angle: float | np.ndarray) -> np.ndarray:
    """`v` (..., 2 or 3) turned by `angle` about world z (z, if given, unchanged). With an array
    of K angles and one vector, the K turned vectors (K, dim)."""
    v = np.asarray(v, float)
    c, s = np.cos(angle), np.sin(angle)
    x = c * v[..., 0] - s * v[..., 1]
    y = s * v[..., 0] + c * v[..., 1]
    parts = [x, y] + ([np.broadcast_to(v[..., 2], np.shape(x))] if v.shape[-1] == 3 else [])
    return np.stack(parts, axis=-1)


def yaw_params(theta: float) -> tuple[float, float]:
    """(tx, ty) with atan2(tx, ty) = theta (the paper's yaw parametrisation)."""
    return math.sin(theta), math.cos(theta)


def closing_yaw(close_dir: np.ndarray) -> float:
    """The hand yaw whose fingers close along the horizontal direction `close_dir` (at yaw theta
    the closing axis is (-sin theta, cos theta))."""
    return math.atan2(-close_dir[0], close_dir[1])


def relative_yaw(r_from: np.ndarray, r_to: np.ndarray) -> float:
    """Rotation about world z taking orientation r_from to r_to (exact when the same face is up)."""
    r = r_to @ r_from.T
    return math.atan2(r[1, 0], r[0, 0])


# ---- actions ---------------------------------------------------------------------------------
def action(primitive: int, point: int, params=()) -> dict:
    p = np.zeros(5, np.float32)
    p[: len(params)] = params
    return {"primitive": int(primitive), "point": int(point), "params": p}


def open_action() -> dict:
    return action(OPEN, 0)


def move_delta_action(delta: np.ndarray, d_yaw: float = 0.0) -> dict:
    """Translate the TCP by `delta` metres, turn by d_yaw. A delta beyond move_delta_scale on
    some axis is shortened along its own direction (not clipped per axis)."""
    p = np.asarray(delta, float) / MOTION.move_delta_scale
    p = p / max(1.0, float(np.max(np.abs(p))))
    return action(MOVE_DELTA, 0, np.r_[p, yaw_params(d_yaw)])


def move_to_action(view: PrivilegedView, pts, mask, target_tcp: np.ndarray, theta: float) -> dict:
    """move_to with the TCP ending at `target_tcp` and the hand at yaw `theta`: grounded on the
    background point from which the target is reachable (|offset| <= d4 per axis) with the
    smallest offset, or, when none reaches, the one with the smallest clipped error."""
    bg = np.flatnonzero(~mask)
    d4 = view.object.max_dimension
    off = (np.asarray(target_tcp, float) - pts[bg]) / d4
    worst = np.max(np.abs(off), axis=1)
    if np.any(worst <= 1.0):
        j = int(np.argmin(worst))
    else:
        err = np.linalg.norm(off - np.clip(off, -1.0, 1.0), axis=1)
        j = int(np.argmin(err))
    return action(MOVE_TO, bg[j], np.r_[np.clip(off[j], -1.0, 1.0), yaw_params(theta)])


def move_to_reaches(view: PrivilegedView, pts, mask, target_tcp, tol: float = 1e-3) -> bool:
    """Whether some background point has `target_tcp` within d4 on every axis."""
    bg = np.flatnonzero(~mask)
    off = np.abs(np.asarray(target_tcp, float) - pts[bg])
    return bool(np.any(np.all(off <= view.object.max_dimension - tol, axis=1)))


# ---- the grasp planner -----------------------------------------------------------------------
def grasp_at(pts, mask, target: np.ndarray, close_dir: np.ndarray) -> dict:
    """Grasp at the observed object point nearest `target` (world), the fingers closing along
    the horizontal direction `close_dir`."""
    obj = np.flatnonzero(mask)
    i = obj[np.argmin(np.linalg.norm(pts[obj] - target, axis=1))]
    return action(GRASP, i, yaw_params(closing_yaw(close_dir)))


def finger_clearance(view: PrivilegedView, centre: np.ndarray, axis: np.ndarray) -> float:
    """How far the open fingers' outer faces, closing along `axis` at `centre`, stay from what
    they could hit: a bin wall around them (xy distance inside the bin) or another free object's
    centre. Infinite when there is nothing."""
    h = view.scene.hand
    reach = h.finger_range + h.pad_size[1] + h.finger_size[1]
    best = np.inf
    for sgn in (-1.0, 1.0):
        tip = centre[:2] + sgn * reach * axis[:2]
        for b in view.scene.bins:
            lo, hi = b.inner_bounds()
            if np.all(tip >= lo - 0.05) and np.all(tip <= hi + 0.05):
                best = min(best, float(np.min(np.r_[tip - lo, hi - tip])))
        for name, pose in view.poses.items():
            if name != view.object.name:
                best = min(best, float(np.linalg.norm(tip - pose.pos[:2])))
    return best


AMPLE_CLEARANCE = 0.02  # metres: fingers this far from walls and other objects are clear


def clearest_dir(view: PrivilegedView, centre: np.ndarray, dirs) -> np.ndarray:
    """Among equivalent horizontal closing directions, one whose fingers clear walls and other
    objects by AMPLE_CLEARANCE (the clearest when none does) and, between those, the one whose
    closing yaw turns the hand least from yaw 0 (modulo pi): away from walls the choice is then
    a function of the object's observed yaw, not of which body axis is which (a cube's are
    indistinguishable in a cloud), so demonstrations teach one grasp yaw, not two."""
    dirs = [np.asarray(d, dtype=float) for d in dirs]
    clear = np.array([finger_clearance(view, centre, d) for d in dirs])
    ok = np.flatnonzero(clear >= min(AMPLE_CLEARANCE, clear.max()))

    def turn(d):
        t = closing_yaw(d) % math.pi
        return min(t, math.pi - t)

    return dirs[min(ok, key=lambda j: turn(dirs[j]))]


def _same_grasp(p, d, q, e, dist: float = 0.01, angle: float = math.radians(10)) -> bool:
    """Whether grasps at points p, q closing along horizontal directions d, e (either sense)
    are the same to `dist` metres and `angle` radians."""
    near = np.linalg.norm(np.asarray(p)[:2] - np.asarray(q)[:2]) < dist
    return bool(near and abs(float(np.asarray(d)[:2] @ np.asarray(e)[:2])) > math.cos(angle))


def single_box(obj) -> bool:
    """Whether `obj` is one box (the grasp rule's case); anything else is planned on its shape."""
    return not obj.convex_parts and len(obj.boxes) == 1


def top_grasp(view: PrivilegedView, pts, mask, avoid: tuple = ()) -> dict:
    """Grasp the object from above. A single box (the tasks' cubes, peg, boxes): at the top of
    its centre (the observed point nearest it), closing along its narrowest horizontal body
    axis or, between equal ones, `clearest_dir`'s (clear of walls and other objects, then the
    least wrist turn). Any other object (convex parts, or several boxes as the L and T shapes, whose
    centre may lie off their material): the grasp `model_grasp` plans on its shape, falling
    back to the top of its centre across its narrowest horizontal extent. With `avoid` (grasps
    that missed from this state, see `model_grasp`), any object takes `model_grasp`'s next best
    (a cube 1.2 cm from a bin wall missed the same box-rule grasp ten times)."""
    pose = view.object_pose
    obj_idx = np.flatnonzero(mask)
    top = np.r_[pose.pos[:2], pts[obj_idx, 2].max()]
    r = quat_to_matrix(pose.quat)
    if avoid or not single_box(view.object):
        planned = model_grasp(view, pts, mask, avoid=avoid)
        if planned is not None:
            return planned
        dirs = _closing_dirs(r)
        widths = np.ptp(_world_vertices(view) @ dirs.T, axis=0)
        cands = dirs[widths <= widths.min() + 1e-3]
        return grasp_at(pts, mask, top, clearest_dir(view, pose.pos, cands))
    size = np.asarray(view.object.boxes[0].size)
    up = int(np.argmax(np.abs(r[2])))  # the body axis closest to world z
    horiz = [a for a in range(3) if a != up]
    narrow = min(size[a] for a in horiz)
    cands = [a for a in horiz if size[a] <= narrow + 1e-6]
    return grasp_at(pts, mask, top, clearest_dir(view, pose.pos, [r[:, a] for a in cands]))


N_DIRS = 12  # closing directions tried, over 180 degrees
LANDING_MAX_OFFSET = 0.01  # metres off the TCP of the material a landing grasp closes on


def grasp_of(action: dict, pts) -> tuple[np.ndarray, np.ndarray]:
    """(point (3,), closing direction (3,)) of a grasp action on the observed points `pts`."""
    theta = yaw_from_params(*action["params"][:2])
    point = np.asarray(pts[action["point"]], float)
    return point, np.array([-math.sin(theta), math.cos(theta), 0.0])


def _closing_dirs(r: np.ndarray) -> np.ndarray:
    """Horizontal unit directions (K, 3): N_DIRS evenly over 180 degrees and the horizontal
    projections of the body axes."""
    a = np.arange(N_DIRS) * np.pi / N_DIRS
    dirs = [np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1)]
    for k in range(3):
        h = np.r_[r[:2, k], 0.0]
        if np.linalg.norm(h) > 0.3:
            dirs.append((h / np.linalg.norm(h))[None])
    return np.concatenate(dirs)


def _world_vertices(view: PrivilegedView) -> np.ndarray:
    pose = view.object_pose
    return view.object.local_vertices() @ quat_to_matrix(pose.quat).T + pose.pos


_HULLS: OrderedDict[int, tuple[object, list]] = OrderedDict()  # id -> (the object, its hulls)
_HULL_CACHE_SIZE = 16


def _part_hulls(obj) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """Per convex part (and box) of `obj`, in its frame: hull planes (A, b) with A x + b <= 0
    inside, the centre and radius of a bounding sphere. Cached for the last few objects (each
    entry holds its object, so an id cannot be reused by another while cached)."""
    from scipy.spatial import ConvexHull

    key = id(obj)
    if key in _HULLS and _HULLS[key][0] is obj:
        _HULLS.move_to_end(key)
    else:
        parts = []
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) / 2
        for b in obj.boxes:
            parts.append(quat_to_matrix(b.quat) @ (corners * b.size).T + np.asarray(b.pos)[:, None])
        parts = [p.T for p in parts] + [np.asarray(p.vertices, float) for p in obj.convex_parts]
        out = []
        for v in parts:
            eq = ConvexHull(v).equations
            c = v.mean(0)
            out.append((eq[:, :3], eq[:, 3], c, float(np.linalg.norm(v - c, axis=1).max())))
        _HULLS[key] = (obj, out)
        while len(_HULLS) > _HULL_CACHE_SIZE:
            _HULLS.popitem(last=False)
    return _HULLS[key][1]


def _solid(view: PrivilegedView, x: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """Which world points (..., 3) lie inside the object (within `tol` of it): inside every
    plane of a part whose bounding sphere (plus `tol`) holds them. The spheres are tested for
    all parts at once and the planes only of the parts a point is near."""
    pose = view.object_pose
    r = quat_to_matrix(pose.quat)
    local = (np.reshape(x, (-1, 3)) - pose.pos) @ r
    hulls = _part_hulls(view.object)
    centres, limits = _spheres(hulls, tol)
    d = local[:, None, :] - centres[None]
    near = np.sqrt(np.add.reduce(d * d, axis=2)) <= limits  # (N, K): np.linalg.norm's sums
    inside = np.zeros(len(local), bool)
    for k in np.flatnonzero(near.any(axis=0)):
        a, b, _, _ = hulls[k]
        rows = np.flatnonzero(near[:, k])
        inside[rows] |= np.all(local[rows] @ a.T + b <= tol, axis=1)
    return inside.reshape(np.shape(x)[:-1])


_SPHERES: dict[str, object] = {}


def _spheres(hulls: list, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """The parts' bounding-sphere centres (K, 3) and radii plus `tol` (K,), of the last hulls."""
    if _SPHERES.get("hulls") is not hulls or _SPHERES.get("tol") != tol:
        _SPHERES.update(
            hulls=hulls,
            tol=tol,
            arrays=(np.array([h[2] for h in hulls]), np.array([h[3] + tol for h in hulls])),
        )
    return _SPHERES["arrays"]


def model_grasp(
    view: PrivilegedView, pts, mask, n_points: int = 32, avoid: tuple = ()
) -> dict | None:
    """A top grasp planned on the object's shape (its convex parts, in its true pose): over
    observed object points (the grasp's grounding, up to `n_points` of the highest) and
    closing directions, keep those where the pads, at the height the grasp takes them to,
    close on material that fits between them. The fingers descend beside the object (the
    columns they travel through are free down to their tips) or land on it: the guarded
    descent then stops with the fingertips on the highest material under them, and the pads
    close at that height, on material within LANDING_MAX_OFFSET of the TCP (a bowl wider than
    the open hand: upside down, both fingers land on its dome; upright, one lands on its floor
    and the pads pinch the wall). Choose the one nearest the object's centre (to 1 cm), then
    one that does not land, then with its material most centred between the pads. None when
    no grasp passes (e.g. an object wider than the opening everywhere). `avoid`: grasps
    (point (3,), closing direction (3,)) already tried and missed; a candidate within 1 cm
    and 10 degrees of one of them is not chosen."""
    h, cfg = view.scene.hand, MOTION
    pose = view.object_pose
    obj_idx = np.flatnonzero(mask)
    if len(obj_idx) == 0:
        return None
    order = obj_idx[np.argsort(-pts[obj_idx, 2])]
    cand = order[:: max(1, len(order) // n_points)][:n_points]
    dirs = _closing_dirs(quat_to_matrix(pose.quat))
    floor = max((b.floor_z for b in view.scene.bins), default=0.0)
    min_tcp = floor + h.finger_bottom + cfg.min_tcp_clearance
    gap = h.finger_range  # each pad's face, open, from the TCP along the closing axis
    outer = gap + h.pad_size[1] + h.finger_size[1]
    t_in = np.arange(-gap + 0.002, gap - 0.0019, 0.002)  # between the open pads
    t_out = np.r_[np.arange(-outer, -gap, 0.003), np.arange(gap + 0.001, outer + 1e-9, 0.003)]
    lateral = np.array([-0.4, 0.0, 0.4]) * h.pad_size[0]  # across the pads
    pad_heights = np.array([-0.4, 0.0, 0.4]) * h.pad_size[2]  # up the pads, from the TCP
    width = np.array([-0.45, 0.0, 0.45]) * h.finger_size[0]  # across the fingers
    top = float(_world_vertices(view)[:, 2].max())
    best, best_key = None, None
    for i in cand:
        p = pts[i]
        tcp_z = max(p[2] - cfg.grasp_depth, min_tcp)
        col_z = np.arange(tcp_z - h.finger_bottom + 0.002, top + 0.003, 0.005)
        for d in dirs:
            side = np.array([-d[1], d[0], 0.0])
            # the fingers' columns, from above the object down to their tips
            xy = (
                p[None, None, None, :2]
                + t_out[:, None, None, None] * d[:2]
                + width[None, :, None, None] * side[:2]
            )
            shape = (len(t_out), len(width), len(col_z))
            cols = np.concatenate(
                [np.broadcast_to(xy, shape + (2,)), np.broadcast_to(col_z[:, None], shape + (1,))],
                -1,
            )
            hit = _solid(view, cols).any(axis=(0, 1))
            landing = bool(hit.any())
            # the TCP's height when the pads close: where the guarded descent stops, with the
            # fingertips on the highest material under them, when a finger lands on the object
            z = float(col_z[hit].max()) + h.finger_bottom if landing else tcp_z
            zs = z + pad_heights
            line = (
                np.r_[p[:2], 0.0][None, None, None]
                + t_in[:, None, None, None] * d
                + lateral[None, :, None, None] * side
                + np.c_[np.zeros((len(zs), 2)), zs][None, None]
            )
            solid = _solid(view, line).any(axis=(1, 2))
            if solid.sum() < 3:  # less than ~5 mm of material between the pads
                continue
            t_mat = t_in[solid]
            mid = 0.5 * (t_mat.min() + t_mat.max())
            if landing and abs(mid) > LANDING_MAX_OFFSET:
                continue  # one pad would drag the object, pressed down by a finger, to the other
            clear = finger_clearance(view, np.r_[p[:2], z], d)
            if clear < 0.005:
                continue
            if any(_same_grasp(p, d, q, e) for q, e in avoid):
                continue
            key = (round(float(np.linalg.norm(p[:2] - pose.pos[:2])) / 0.01), landing, abs(mid))
            if best_key is None or key < best_key:
                best, best_key = (i, d), key
    if best is None:
        return None
    i, d = best
    return action(GRASP, i, yaw_params(closing_yaw(d)))


# ---- the place planner -----------------------------------------------------------------------
def tcp_offset(view: PrivilegedView) -> np.ndarray:
    """Held object's centre minus the measured TCP (world frame, metres)."""
    return view.object_pose.pos - np.asarray(view.hand_measured[:3])


def place_target(view: PrivilegedView, centre: np.ndarray, d_yaw: float = 0.0):
    """TCP position and yaw that put the held object's centre at `centre` after the hand turns
    by `d_yaw` from its commanded yaw (the object's offset from the TCP turns with the hand)."""
    target = np.asarray(centre, float) - rotate_xy(tcp_offset(view), d_yaw)
    return target, float(view.hand_command[3]) + d_yaw


def place_action(view: PrivilegedView, pts, mask, centre: np.ndarray, d_yaw: float = 0.0):
    """One move_to that brings the held object's centre to `centre`, turned by `d_yaw`."""
    target, yaw = place_target(view, centre, d_yaw)
    return move_to_action(view, pts, mask, target, wrap_angle(yaw))


def _travel_along_closing(view, centre: np.ndarray, yaw: float, d: np.ndarray) -> np.ndarray:
    """For candidate turns `d` (K,): the component (metres) along the hand's closing axis of the
    horizontal travel that would bring the held object to `centre` after turning by d."""
    rel_d = rotate_xy(tcp_offset(view)[:2], d)
    v = np.asarray(centre[:2], float) - rel_d - np.asarray(view.hand_measured[:2])
    axis = np.stack([-np.sin(yaw + d), np.cos(yaw + d)], axis=1)
    return np.abs(np.sum(v * axis, axis=1))


def _aligning_turn(view, centre: np.ndarray, yaw: float) -> tuple[float, float]:
    """The yaw change in [-90, 90] degrees (1-degree grid, the smallest among near-equals)
    after which the travel to `centre` runs across the hand's closing axis, and the travel's
    remaining component along that axis (metres)."""
    d = np.radians(np.arange(-90, 91))
    along = _travel_along_closing(view, centre, yaw, d) + 1e-4 * np.abs(d)
    k = int(np.argmin(along))
    return float(d[k]), float(along[k] - 1e-4 * abs(d[k]))


def carry_action(
    view: PrivilegedView,
    pts,
    mask,
    centre: np.ndarray,
    approach: float,
    done_xy: float = 0.01,
    down_xy: float | None = None,
    max_along: float = 0.003,
) -> dict | None:
    """The next move that brings the held object's centre to `centre`, ending straight down
    from a hover pose `approach` above the target. Returns None when the object is there
    (within `done_xy` horizontally, 6 mm vertically); it goes down from the hover pose once
    within `down_xy` (default `done_xy`) of the target.

    The fingers hold an object by friction across the closing axis only: along it a held
    object can slide between the fingers when the hand accelerates (PyBullet: the two finger
    motors push with equal saturated forces, so nothing centres it). So before a horizontal
    travel whose component along the closing axis exceeds `max_along` the hand first turns
    (move_delta, yaw only) so that the travel runs across that axis, then travels to the hover
    pose (move_to when a background point reaches it, else move_delta), then goes straight
    down; the object's offset in the hand is measured anew before every move."""
    target, yaw = place_target(view, centre)
    tcp = np.asarray(view.hand_measured[:3])
    err = target - tcp
    exy = float(np.linalg.norm(err[:2]))
    if exy < done_xy and abs(err[2]) < 0.006:
        return None
    if exy < (done_xy if down_xy is None else down_xy) and err[2] <= 0.0:  # straight down
        return move_delta_action(np.r_[0.0, 0.0, err[2]])
    along = float(_travel_along_closing(view, centre, yaw, np.zeros(1))[0])
    if along > max_along:
        d, after = _aligning_turn(view, centre, yaw)
        if abs(d) > math.radians(3) and after < along / 2:
            return move_delta_action(np.zeros(3), d)
    hover = target + [0.0, 0.0, approach]
    if move_to_reaches(view, pts, mask, hover):
        return move_to_action(view, pts, mask, hover, wrap_angle(yaw))
    return move_delta_action(hover - tcp)
