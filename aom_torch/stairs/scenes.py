"""Small synthetic scenes for the stairway tests and benchmarks: meshes, depth, camera paths.

This is a test and benchmark helper (as kornia's ``testing`` module), not the scene generator
of :mod:`aom_torch.sim`. It builds what chapter 3 needs and the general generator may not
have: straight stair flights with a top landing, and the negative scenes of the evaluation
(a ramp of the same pitch, a shelf unit, a cabinet of drawers, a single curb, a corridor).

Stages:
    1. meshes as ``(V, 3)`` float32 vertices and ``(F, 3)`` uint32 triangles
       (:func:`stair_mesh`, :func:`ramp_mesh`, ...), combined in a :class:`Scene`;
    2. depth by ray casting with Open3D's ``RaycastingScene`` (:meth:`Scene.render`),
       optionally with Kinect-like sensor effects (:func:`kinect_depth`): disparity noise that
       is spatially correlated, 1/8-pixel disparity quantisation, the projector shadow
       (pixels the IR projector, 7.5 cm to the side, cannot see are invalid) and a range cut;
    3. camera paths like a teleoperated ground robot's (:func:`robot_path`) and odometry-like
       pose drift (:func:`add_pose_drift`).

Stair geometry (local frame): x runs up the flight, y across it, z up; the first riser stands
at ``x = 0``; nosing ``i`` (``i = 1 .. N``) is the edge at ``x = (i - 1) d, z = i h``, the last
one being the edge of the top landing. The flight's box runs ``D = N d`` (first riser to the
back of the top step, as DESIGN.md's example and :mod:`aom_torch.sim.stairs`), rises ``H = N h``
and is ``W`` wide.

Example:
    >>> import numpy as np
    >>> from aom_torch.core.types import CameraIntrinsics
    >>> scene = Scene.with_floor()
    >>> _ = scene.add_stairway(StairSpec(0.18, 0.28, 1.0, 5, position=(3.0, 0.0), yaw=0.0))
    >>> pose = camera_pose([0.0, 0.0, 0.5], yaw=0.0, pitch=0.2)
    >>> depth = scene.render(pose, CameraIntrinsics.kinect_default(160, 120))
    >>> depth.shape, bool(depth[110, 80] > 0), bool(depth[0, 0] > 0)  # floor below, sky above
    ((120, 160), True, False)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from aom_torch.core.geometry import invert_rigid
from aom_torch.core.types import CameraIntrinsics

__all__ = ["StairSpec", "Scene", "stair_mesh", "box_mesh", "ramp_mesh", "camera_pose",
           "kinect_depth", "robot_path", "add_pose_drift", "negative_scene", "NEGATIVE_SCENES",
           "level_pose", "write_tum_sequence"]

Mesh = tuple[np.ndarray, np.ndarray]

_BOX_FACES = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                       [2, 3, 7], [2, 7, 6], [1, 2, 6], [1, 6, 5], [0, 4, 7], [0, 7, 3]], dtype=np.uint32)


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box_mesh(lo: Sequence[float], hi: Sequence[float], yaw: float = 0.0,
             origin: Sequence[float] = (0.0, 0.0, 0.0)) -> Mesh:
    """An axis-aligned box ``lo..hi`` (local), yawed about z and moved to ``origin``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array([[lo[0], lo[1], lo[2]], [hi[0], lo[1], lo[2]], [hi[0], hi[1], lo[2]], [lo[0], hi[1], lo[2]],
                        [lo[0], lo[1], hi[2]], [hi[0], lo[1], hi[2]], [hi[0], hi[1], hi[2]], [lo[0], hi[1], hi[2]]])
    v = corners @ _yaw_matrix(yaw).T + np.asarray(origin, float)
    return v.astype(np.float32), _BOX_FACES.copy()


def _concat(meshes: Sequence[Mesh]) -> Mesh:
    vs, fs, off = [], [], 0
    for v, f in meshes:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.concatenate(vs).astype(np.float32), np.concatenate(fs).astype(np.uint32)


@dataclass(frozen=True)
class StairSpec:
    """A straight flight: step height/depth (nosing to nosing), width, number of risers.

    ``position`` is the world ``(x, y)`` of the middle of the first riser's foot, ``yaw`` the
    direction of ascent (radians from world x), ``base`` the floor height under it.
    """

    step_height: float
    step_depth: float
    width: float
    num_steps: int
    position: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0
    base: float = 0.0
    landing_depth: float = 1.0
    side_walls: bool = False

    @property
    def pitch_deg(self) -> float:
        return math.degrees(math.atan2(self.step_height, self.step_depth))

    @property
    def run(self) -> float:
        """Horizontal run of the flight, first riser to the back of the top step: ``N d``."""
        return self.num_steps * self.step_depth

    @property
    def rise(self) -> float:
        return self.num_steps * self.step_height

    def local_to_world(self, pts: np.ndarray) -> np.ndarray:
        return np.asarray(pts, float) @ _yaw_matrix(self.yaw).T + np.array([*self.position, self.base])

    def nosings(self) -> np.ndarray:
        """``(N, 2, 3)`` world end points of the nosing edges, bottom step first."""
        i = np.arange(1, self.num_steps + 1)
        x = (i - 1) * self.step_depth
        z = i * self.step_height
        half = self.width / 2
        a = np.stack([x, -half * np.ones_like(x), z], 1)
        b = np.stack([x, half * np.ones_like(x), z], 1)
        return np.stack([self.local_to_world(a), self.local_to_world(b)], 1)

    def box(self) -> tuple[np.ndarray, np.ndarray, float]:
        """World centre, size ``(D, W, H)`` and yaw of the flight's box (DESIGN.md)."""
        c_local = np.array([self.run / 2, 0.0, self.rise / 2])
        return self.local_to_world(c_local[None])[0], np.array([self.run, self.width, self.rise]), self.yaw

    def truth(self) -> dict[str, float]:
        """The parameters of map.json for this flight."""
        return {"step_height": self.step_height, "step_depth": self.step_depth, "width": self.width,
                "height": self.rise, "depth": self.run, "pitch_deg": self.pitch_deg,
                "num_steps": self.num_steps}


def stair_mesh(spec: StairSpec) -> Mesh:
    """Solid stair flight (one box per step, down to the floor) with its top landing."""
    n, h, d, w = spec.num_steps, spec.step_height, spec.step_depth, spec.width
    x_end = (n - 1) * d + spec.landing_depth
    parts = [box_mesh([(i - 1) * d, -w / 2, (i - 1) * h], [x_end, w / 2, i * h]) for i in range(1, n + 1)]
    if spec.side_walls:
        top = spec.rise + 1.0
        parts += [box_mesh([-0.5, -w / 2 - 0.1, 0.0], [x_end, -w / 2, top]),
                  box_mesh([-0.5, w / 2, 0.0], [x_end, w / 2 + 0.1, top])]
    v, f = _concat(parts)
    return spec.local_to_world(v).astype(np.float32), f


def ramp_mesh(length: float, rise: float, width: float, position=(0.0, 0.0), yaw: float = 0.0,
              landing_depth: float = 1.0) -> Mesh:
    """A solid wedge rising ``rise`` over ``length`` (same pitch as a flight), then a landing."""
    w2 = width / 2
    x1 = length + landing_depth
    v = np.array([[0, -w2, 0], [length, -w2, rise], [x1, -w2, rise], [x1, -w2, 0],
                  [0, w2, 0], [length, w2, rise], [x1, w2, rise], [x1, w2, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6], [0, 4, 5], [0, 5, 1], [1, 5, 6], [1, 6, 2],
                  [2, 6, 7], [2, 7, 3], [0, 3, 7], [0, 7, 4]], dtype=np.uint32)
    v = v @ _yaw_matrix(yaw).T + np.array([*position, 0.0])
    return v.astype(np.float32), f


@dataclass
class Scene:
    """Triangle meshes in the world frame (z up) plus the stairways they contain."""

    meshes: list[Mesh] = field(default_factory=list)
    stairways: list[StairSpec] = field(default_factory=list)
    _rc: object = field(default=None, repr=False)

    @classmethod
    def with_floor(cls, half: float = 30.0) -> "Scene":
        s = cls()
        s.add(box_mesh([-half, -half, -0.1], [half, half, 0.0]))
        return s

    def add(self, mesh: Mesh) -> "Scene":
        self.meshes.append(mesh)
        self._rc = None
        return self

    def add_stairway(self, spec: StairSpec) -> "Scene":
        self.stairways.append(spec)
        return self.add(stair_mesh(spec))

    def _scene(self):
        if self._rc is None:
            import open3d as o3d

            rc = o3d.t.geometry.RaycastingScene()
            v, f = _concat(self.meshes)
            rc.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
            self._rc = rc
        return self._rc

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Ray parameter of the first hit for ``(N, 3)`` rays (inf where nothing is hit)."""
        import open3d as o3d

        rays = np.concatenate([origins, directions], 1).astype(np.float32)
        return self._scene().cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()

    def render(self, T_world_cam: np.ndarray, intr: CameraIntrinsics) -> np.ndarray:
        """Ideal z-depth ``(H, W)`` float32 metres of the camera at ``T_world_cam``, 0 = no hit."""
        return _render(self, T_world_cam, intr)[0]

    def render_incidence(self, T_world_cam: np.ndarray, intr: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
        """Ideal z-depth and ``|cos|`` of the incidence angle ``(H, W)`` (for sensor models)."""
        import open3d as o3d

        u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
        rays_cam = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u, dtype=float)], -1)
        dirs = rays_cam.reshape(-1, 3) @ T_world_cam[:3, :3].T
        org = np.broadcast_to(T_world_cam[:3, 3], dirs.shape)
        rays = np.concatenate([org, dirs], 1).astype(np.float32)
        hit = self._scene().cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy()
        n = hit["primitive_normals"].numpy()
        cos = np.abs((n * dirs).sum(1)) / np.linalg.norm(dirs, axis=1)
        ok = np.isfinite(t)
        depth = np.where(ok, t, 0.0).astype(np.float32).reshape(intr.height, intr.width)
        return depth, np.where(ok, cos, 0.0).astype(np.float32).reshape(intr.height, intr.width)


def _render(scene: Scene, T: np.ndarray, intr: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    rays_cam = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u, dtype=float)], -1)
    dirs = rays_cam.reshape(-1, 3) @ T[:3, :3].T  # unnormalised: t_hit is the z-depth
    org = np.broadcast_to(T[:3, 3], dirs.shape)
    t = scene.cast(org, dirs)
    depth = np.where(np.isfinite(t), t, 0.0).astype(np.float32).reshape(intr.height, intr.width)
    pts = org + dirs * np.where(np.isfinite(t), t, 0.0)[:, None]
    return depth, pts


def camera_pose(position: Sequence[float], yaw: float, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """Camera-to-world pose (OpenCV axes) at ``position`` looking along ``yaw`` (from world x),
    tilted up by ``pitch`` and rolled by ``roll`` (radians)."""
    fwd = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), math.sin(pitch)])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(fwd, right)
    r = np.stack([right, down, fwd], 1)
    if roll:
        c, s = math.cos(roll), math.sin(roll)
        r = r @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = r, np.asarray(position, float)
    return t


def kinect_depth(scene: Scene, T_world_cam: np.ndarray, intr: CameraIntrinsics, rng: np.random.Generator,
                 noise: float = 1.0, baseline: float = 0.075, max_range: float = 6.0,
                 shadows: bool = True) -> np.ndarray:
    """Depth with Kinect-like effects (metres, 0 = invalid).

    Disparity ``f b / z`` gets spatially correlated Gaussian noise of ``0.07 * noise`` pixels
    (giving the axial sigma of about 1.4 cm at 3 m reported for the Kinect), is rounded to
    1/8 pixel, and turned back into depth; pixels whose point the projector (``baseline`` to
    the camera's +x) cannot see, and pixels beyond ``max_range``, are invalid.
    """
    import cv2

    depth, pts = _render(scene, T_world_cam, intr)
    valid = depth > 0
    if shadows:
        proj = T_world_cam[:3, 3] + T_world_cam[:3, 0] * baseline
        idx = np.flatnonzero(valid.reshape(-1))
        d = pts[idx] - proj
        dist = np.linalg.norm(d, axis=1)
        t = scene.cast(np.broadcast_to(proj, d.shape), d / dist[:, None])
        occluded = t < dist - 0.01 * np.maximum(dist, 1.0)
        valid.reshape(-1)[idx[occluded]] = False
    fb = intr.fx * baseline
    disp = np.where(valid, fb / np.where(valid, depth, 1.0), 0.0)
    if noise > 0:
        white = rng.standard_normal(depth.shape).astype(np.float32)
        corr = cv2.GaussianBlur(white, (0, 0), 1.0)
        corr /= max(float(corr.std()), 1e-6)
        disp = disp + 0.07 * noise * (0.5 * corr + 0.866 * rng.standard_normal(depth.shape))
        disp = np.round(disp * 8.0) / 8.0
    out = np.where(valid & (disp > 0), fb / np.where(disp > 0, disp, 1.0), 0.0).astype(np.float32)
    out[out > max_range] = 0.0
    return out


def robot_path(target: Sequence[float], n: int, rng: np.random.Generator, start_distance: float = 5.0,
               end_distance: float = 1.6, approach_yaw: float = 0.0, camera_height: float = 0.5,
               camera_pitch: float = math.radians(12.0), weave: float = 0.6, look_jitter: float = 0.25,
               facing: Optional[float] = None) -> list[np.ndarray]:
    """Camera poses of a teleoperated ground robot driving towards ``target`` (world x, y).

    The robot starts ``start_distance`` from the target along the bearing ``approach_yaw``
    (measured from the target, e.g. the stair's down-slope direction), weaves laterally by up
    to ``weave`` metres, stops ``end_distance`` from it, and looks roughly at the target with
    a slowly varying heading offset of up to ``look_jitter`` radians; a small camera roll and
    pitch wobble mimic the chassis on an uneven floor.
    """
    target = np.asarray(target, float)[:2]
    s = np.linspace(0.0, 1.0, n)
    dist = start_distance + (end_distance - start_distance) * (1 - np.cos(np.pi * s)) / 2
    phase = rng.uniform(0, 2 * np.pi, 3)
    lateral = weave * np.sin(2 * np.pi * 1.3 * s + phase[0]) * np.sin(np.pi * s) ** 0.5
    axis = np.array([math.cos(approach_yaw), math.sin(approach_yaw)])
    perp = np.array([-axis[1], axis[0]])
    poses = []
    for k in range(n):
        xy = target + axis * dist[k] + perp * lateral[k]
        look = target - xy if facing is None else np.array([math.cos(facing), math.sin(facing)])
        yaw = math.atan2(look[1], look[0]) + look_jitter * math.sin(2 * np.pi * 0.9 * s[k] + phase[1])
        pitch = camera_pitch + 0.03 * math.sin(2 * np.pi * 3.1 * s[k] + phase[2])
        roll = 0.02 * math.sin(2 * np.pi * 2.3 * s[k] + phase[2])
        poses.append(camera_pose([xy[0], xy[1], camera_height], yaw, pitch, roll))
    return poses


def add_pose_drift(poses: Sequence[np.ndarray], rng: np.random.Generator, trans_per_sqrt_m: float = 0.02,
                   yaw_deg_per_sqrt_m: float = 0.5, tilt_deg_per_sqrt_m: float = 0.05) -> list[np.ndarray]:
    """Poses as odometry would report them: a random walk in translation and heading.

    Errors grow with the square root of the distance travelled: ``trans_per_sqrt_m`` metres
    and ``yaw_deg_per_sqrt_m`` degrees of heading after one metre (roll and pitch drift far
    less, as an IMU keeps them referenced to gravity). The first pose is exact.
    """
    out = [np.array(poses[0], float)]
    err_t = np.zeros(3)
    err_r = np.eye(3)
    for a, b in zip(poses[:-1], poses[1:]):
        ds = float(np.linalg.norm(b[:3, 3] - a[:3, 3])) + 0.002
        err_t = err_t + rng.normal(0, trans_per_sqrt_m * math.sqrt(ds), 3) * np.array([1, 1, 0.3])
        dyaw = math.radians(rng.normal(0, yaw_deg_per_sqrt_m * math.sqrt(ds)))
        tilt = np.radians(rng.normal(0, tilt_deg_per_sqrt_m * math.sqrt(ds), 2))
        err_r = _yaw_matrix(dyaw) @ _small_rotation(tilt[0], tilt[1]) @ err_r
        t = np.array(b, float)
        # the error rotates the world about the robot's position, as heading drift does
        t[:3, :3] = err_r @ b[:3, :3]
        t[:3, 3] = b[:3, 3] + err_t
        out.append(t)
    return out


def _small_rotation(rx: float, ry: float) -> np.ndarray:
    cx, sx, cy, sy = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry)
    return np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]]) @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])


# ----------------------------------------------------------------------------- negative scenes
def _room_walls(scene: Scene, half_x: float, half_y: float, height: float = 3.0, t: float = 0.1) -> None:
    scene.add(box_mesh([-half_x - t, -half_y, 0], [-half_x, half_y, height]))
    scene.add(box_mesh([half_x, -half_y, 0], [half_x + t, half_y, height]))
    scene.add(box_mesh([-half_x, -half_y - t, 0], [half_x, -half_y, height]))
    scene.add(box_mesh([-half_x, half_y, 0], [half_x, half_y + t, height]))


def negative_scene(name: str) -> tuple[Scene, np.ndarray]:
    """A scene without a stairway and the world ``(x, y)`` point of interest to drive towards.

    Names (:data:`NEGATIVE_SCENES`): ``ramp`` (a wedge of the pitch of the first trial,
    37.7 degrees, with a landing), ``shelves`` (a shelf unit: boards every 35 cm on a back
    panel — parallel depth edges on a vertical plane), ``cabinet`` (a chest of drawers with
    recessed gaps and protruding drawer fronts), ``curb`` (one 15 cm step onto a long
    platform), ``corridor`` (2 m wide, door frames, skirting boards, a ceiling).
    """
    s = Scene.with_floor()
    poi = np.array([3.0, 0.0])
    if name == "ramp":
        s.add(ramp_mesh(1.6, 1.6 * 19.6 / 25.4, 1.0, position=(3.0, 0.0)))
        _room_walls(s, 8, 6)
    elif name == "shelves":
        x0 = 3.5
        s.add(box_mesh([x0, -0.8, 0], [x0 + 0.05, 0.8, 2.1]))  # back panel
        for zb in np.arange(0.05, 2.05, 0.35):
            s.add(box_mesh([x0 - 0.35, -0.8, zb], [x0, 0.8, zb + 0.025]))
        s.add(box_mesh([x0 - 0.35, -0.82, 0], [x0, -0.8, 2.1]))
        s.add(box_mesh([x0 - 0.35, 0.8, 0], [x0, 0.82, 2.1]))
        _room_walls(s, 8, 6)
        poi = np.array([x0, 0.0])
    elif name == "cabinet":
        x0 = 3.5
        s.add(box_mesh([x0, -0.6, 0], [x0 + 0.5, 0.6, 1.3]))
        for i, zb in enumerate(np.arange(0.1, 1.25, 0.2)):
            s.add(box_mesh([x0 - 0.03 - 0.02 * (i % 2), -0.55, zb + 0.01], [x0, 0.55, zb + 0.18]))
        s.add(box_mesh([x0 + 0.5, -3, 0], [x0 + 0.6, 3, 3.0]))  # wall behind
        _room_walls(s, 8, 6)
        poi = np.array([x0, 0.0])
    elif name == "curb":
        s.add(box_mesh([3.0, -4, 0], [9.0, 4, 0.15]))
        s.add(box_mesh([9.0, -4, 0], [9.2, 4, 3.0]))
        poi = np.array([3.5, 0.0])
    elif name == "corridor":
        w, length = 1.0, 12.0
        s.add(box_mesh([-2, -w - 0.1, 0], [length, -w, 2.6]))
        s.add(box_mesh([-2, w, 0], [length, w + 0.1, 2.6]))
        s.add(box_mesh([-2, -w, 2.6], [length, w, 2.7]))
        s.add(box_mesh([length, -w, 0], [length + 0.1, w, 2.6]))
        for xd in (2.0, 5.0, 8.0):  # door frames standing out of the walls
            s.add(box_mesh([xd, -w, 0], [xd + 0.05, -w + 0.05, 2.05]))
            s.add(box_mesh([xd + 0.9, -w, 0], [xd + 0.95, -w + 0.05, 2.05]))
            s.add(box_mesh([xd, -w, 2.0], [xd + 0.95, -w + 0.05, 2.05]))
            s.add(box_mesh([xd + 1.5, w - 0.05, 0], [xd + 1.55, w, 2.05]))
            s.add(box_mesh([xd + 2.4, w - 0.05, 0], [xd + 2.45, w, 2.05]))
        s.add(box_mesh([-2, -w, 0], [length, -w + 0.01, 0.1]))  # skirting boards
        s.add(box_mesh([-2, w - 0.01, 0], [length, w, 0.1]))
        poi = np.array([8.0, 0.0])
    else:
        raise ValueError(f"unknown negative scene {name!r}; choose from {NEGATIVE_SCENES}")
    return s, poi


NEGATIVE_SCENES: tuple[str, ...] = ("ramp", "shelves", "cabinet", "curb", "corridor")


def level_pose(camera_height: float = 1.0) -> np.ndarray:
    """Pose of a level camera looking along world +x (for frames that come without a pose)."""
    return camera_pose([0.0, 0.0, camera_height], 0.0, 0.0)


def invert(T: np.ndarray) -> np.ndarray:
    return invert_rigid(T)


def write_tum_sequence(folder, depths: Sequence[np.ndarray], poses: Sequence[Optional[np.ndarray]],
                       intr: CameraIntrinsics, depth_scale: float = 5000.0, t0: float = 1000.0,
                       fps: float = 10.0) -> None:
    """Write frames as a TUM RGB-D folder (grey RGB from depth, 16-bit depth, poses, camera.yaml).

    A pose of None leaves the frame without a ground-truth line.
    """
    import cv2
    from pathlib import Path

    from aom_torch.core.geometry import pose_to_tum

    root = Path(folder)
    (root / "rgb").mkdir(parents=True, exist_ok=True)
    (root / "depth").mkdir(exist_ok=True)
    rgb_lines, depth_lines, gt_lines = ["# rgb"], ["# depth"], ["# timestamp tx ty tz qx qy qz qw"]
    for i, (d, T) in enumerate(zip(depths, poses)):
        t = t0 + i / fps
        name = f"{t:.6f}.png"
        grey = np.clip(np.asarray(d) / 6.0 * 255, 0, 255).astype(np.uint8)
        cv2.imwrite(str(root / "rgb" / name), np.repeat(grey[..., None], 3, axis=2))
        raw = np.clip(np.rint(np.asarray(d, dtype=np.float64) * depth_scale), 0, 65535).astype(np.uint16)
        cv2.imwrite(str(root / "depth" / name), raw)
        rgb_lines.append(f"{t:.6f} rgb/{name}")
        depth_lines.append(f"{t:.6f} depth/{name}")
        if T is not None:
            gt_lines.append(f"{t:.6f} " + " ".join(f"{v:.9f}" for v in pose_to_tum(np.asarray(T))))
    (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    (root / "groundtruth.txt").write_text("\n".join(gt_lines) + "\n")
    (root / "camera.yaml").write_text(
        f"image_width: {intr.width}\nimage_height: {intr.height}\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
        f"  data: [{intr.fx}, 0.0, {intr.cx}, 0.0, {intr.fy}, {intr.cy}, 0.0, 0.0, 1.0]\n")
