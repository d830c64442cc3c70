"""Goal flow the way a real robot must compute it: register the observed object to the goal cloud.

In simulation the goal flow comes from ground-truth correspondences (the object's pose and the
goal pose). A real robot only has two point clouds: the object now, and the object at its goal.
`register` aligns them with open3d: global registration (RANSAC over FPFH feature matches)
followed by point-to-plane ICP. `registered_flow` turns the estimated transform into per-point
flow, and `RegistrationError` measures it against the truth.

The goal cloud here is the object's model surface at the goal pose (a complete scan of the goal,
as the paper's real-world setup records one before the episode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sgmp_bench.spec import quat_to_matrix
from sgmp_bench.tasks.base import Pose


@dataclass(frozen=True)
class RegistrationConfig:
    voxel: float = 0.005  # metres; features and ICP run on this grid
    normal_radius: float = 0.015
    feature_radius: float = 0.025
    ransac_distance: float = 0.0075
    ransac_iterations: int = 20000
    ransac_confidence: float = 0.999
    icp_distance: float = 0.004
    seed: int = 0


@dataclass(frozen=True)
class RegistrationResult:
    transform: np.ndarray  # (4, 4) world-frame transform taking the observed object to the goal
    fitness: float  # open3d's inlier fraction of the final ICP
    rmse: float


@dataclass(frozen=True)
class RegistrationError:
    rotation_deg: float  # angle of the estimated vs true relative rotation
    translation_m: float  # distance between where the two transforms put the object's centre
    adds_m: float  # mean distance of the model moved by the estimate to the nearest goal point

    def as_dict(self) -> dict[str, float]:
        return {
            "rotation_deg": self.rotation_deg,
            "translation_m": self.translation_m,
            "adds_m": self.adds_m,
        }


def _cloud(points: np.ndarray, cfg: RegistrationConfig):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    pcd = pcd.voxel_down_sample(cfg.voxel)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.normal_radius, max_nn=30))
    fpfh = o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.feature_radius, max_nn=100)
    )
    return pcd, fpfh


def register(
    observed: np.ndarray, goal: np.ndarray, cfg: RegistrationConfig | None = None
) -> RegistrationResult:
    """Estimate the rigid transform taking the `observed` object points (M, 3) onto the `goal`
    cloud (G, 3): RANSAC on FPFH correspondences, then point-to-plane ICP."""
    import open3d as o3d

    cfg = cfg or RegistrationConfig()
    reg = o3d.pipelines.registration
    o3d.utility.random.seed(cfg.seed)
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    src, src_f = _cloud(observed, cfg)
    dst, dst_f = _cloud(goal, cfg)
    if len(src.points) < 5 or len(dst.points) < 5:
        raise ValueError(
            f"registration needs at least 5 points per cloud after voxelisation, got "
            f"{len(src.points)} observed and {len(dst.points)} goal points"
        )
    coarse = reg.registration_ransac_based_on_feature_matching(
        src,
        dst,
        src_f,
        dst_f,
        True,  # mutual filter
        cfg.ransac_distance,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [
            reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
            reg.CorrespondenceCheckerBasedOnDistance(cfg.ransac_distance),
        ],
        reg.RANSACConvergenceCriteria(cfg.ransac_iterations, cfg.ransac_confidence),
    )
    fine = reg.registration_icp(
        src,
        dst,
        cfg.icp_distance,
        coarse.transformation,
        reg.TransformationEstimationPointToPlane(),
        reg.ICPConvergenceCriteria(max_iteration=50),
    )
    return RegistrationResult(np.asarray(fine.transformation), fine.fitness, fine.inlier_rmse)


def registered_flow(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """Per-point flow (M, 3) of `points` under a 4x4 transform."""
    return points @ transform[:3, :3].T + transform[:3, 3] - points


def true_transform(current: Pose, goal: Pose) -> np.ndarray:
    """The world-frame transform that takes the object from `current` to `goal`."""
    rc, rg = quat_to_matrix(current.quat), quat_to_matrix(goal.quat)
    t = np.eye(4)
    t[:3, :3] = rg @ rc.T
    t[:3, 3] = goal.pos - t[:3, :3] @ current.pos
    return t


def error(
    estimate: np.ndarray, current: Pose, goal: Pose, model_points: np.ndarray
) -> RegistrationError:
    """How far an estimated transform is from the truth, for an object with `model_points`
    (object frame)."""
    truth = true_transform(current, goal)
    r = estimate[:3, :3] @ truth[:3, :3].T
    angle = float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1.0, 1.0))))
    moved = lambda t, p: p @ t[:3, :3].T + t[:3, 3]  # noqa: E731
    centre_err = float(np.linalg.norm(moved(estimate, current.pos) - moved(truth, current.pos)))
    world_now = current.apply(model_points)
    est_goal = moved(estimate, world_now)
    adds = float(cKDTree(goal.apply(model_points)).query(est_goal)[0].mean())
    return RegistrationError(angle, centre_err, adds)


def kabsch(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """The least-squares rigid transform (4, 4) taking `points` (M, 3) onto `targets` (M, 3)."""
    pc, tc = points.mean(axis=0), targets.mean(axis=0)
    h = (points - pc).T @ (targets - tc)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = tc - r @ pc
    return t
