"""Occupancy grid from depth + poses, and its ROS map_server files (aom_torch.viz.occupancy)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from aom_torch.core.errors import InputError
from aom_torch.core.types import CameraIntrinsics, Frame
from aom_torch.viz.occupancy import (FREE_PIXEL, OCCUPIED_PIXEL, UNKNOWN_PIXEL, DepthView, OccupancyConfig,
                                     OccupancyGrid, bresenham, occupancy_from_frames, occupancy_from_sequence,
                                     plane_axes, read_map_server, virtual_scan, write_map_server)


def bresenham_loop(x0: int, y0: int, x1: int, y1: int) -> list[tuple[int, int]]:
    """Textbook integer Bresenham (first octant: error term, step when it passes half a cell),
    brought to the other octants by swapping and mirroring the axes."""
    dx, dy = x1 - x0, y1 - y0
    steep = abs(dy) > abs(dx)
    if steep:
        dx, dy = dy, dx
    sx, sy = (1 if dx >= 0 else -1), (1 if dy >= 0 else -1)
    dx, dy = abs(dx), abs(dy)
    out = []
    err = 2 * dy - dx     # > 0: the line has passed the middle between two cells
    a, b = 0, 0
    for _ in range(dx + 1):
        out.append((x0 + sy * b, y0 + sx * a) if steep else (x0 + sx * a, y0 + sy * b))
        if err > 0:
            b += 1
            err -= 2 * dx
        err += 2 * dy
        a += 1
    return out


def test_bresenham_matches_the_textbook_loop_on_random_lines_of_every_octant():
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 50):
        s = rng.integers(-20, 20, (n, 2))
        e = rng.integers(-20, 20, (n, 2))
        e[0] = s[0] + rng.integers(-1, 2, 2)          # very short lines too
        cells, idx, last = bresenham(s, e)
        for i in range(n):
            got = [tuple(c) for c in cells[idx == i].tolist()]
            assert got == bresenham_loop(*s[i], *e[i]), (s[i], e[i])
            assert last[idx == i].tolist() == [False] * (len(got) - 1) + [True]


def test_bresenham_lines_are_8_connected_and_end_on_their_end_points():
    s = np.array([[0, 0], [5, 5], [3, -2], [0, 0]])
    e = np.array([[9, -4], [5, 5], [-6, 11], [0, -13]])
    cells, idx, last = bresenham(s, e)
    for i in range(len(s)):
        c = cells[idx == i]
        assert c[0].tolist() == s[i].tolist() and c[-1].tolist() == e[i].tolist()
        assert np.all(np.abs(np.diff(c, axis=0)).max(axis=1) == 1) if len(c) > 1 else True
        assert len(c) == np.abs(e[i] - s[i]).max() + 1


def test_bresenham_refuses_mismatched_inputs():
    with pytest.raises(InputError, match="same shape"):
        bresenham(np.zeros((2, 2)), np.zeros((3, 2)))


def _wall_frame(distance: float, cam_height: float = 0.5, w: int = 64, h: int = 48) -> Frame:
    """A camera at (0, 0, cam_height) looking along world +x at a flat wall x = distance."""
    K = CameraIntrinsics(50.0, 50.0, (w - 1) / 2, (h - 1) / 2, w, h)
    depth = np.full((h, w), distance, dtype=np.float32)       # a plane facing the camera: z = distance
    T = np.eye(4)
    T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)  # cam z -> world x, cam y -> -z
    T[:3, 3] = [0.0, 0.0, cam_height]
    return Frame(np.zeros((h, w, 3), np.uint8), depth, K, T, 0.0)


def test_a_flat_wall_in_front_of_the_camera_is_occupied_at_its_distance_and_free_before_it():
    d, res = 2.0, 0.05
    cfg = OccupancyConfig(resolution=res, pixel_stride=1, min_height=0.05, max_height=1.0, min_hits=1)
    g = occupancy_from_frames([_wall_frame(d)], cfg)
    tri = g.trinary()
    X, Y = g.cell_centers()
    occ = tri == 100
    # the wall is the plane x = 2.0: its cells are the column [2.00, 2.05)
    assert occ.any()
    assert np.all(np.abs(X[occ] - (d + res / 2)) < 1e-9)
    # its width at the wall: the outer pixel centres are +-(w - 1)/2 / fx * d = +-1.26 m off the axis
    ys = Y[occ]
    assert ys.min() == pytest.approx(-1.26, abs=res) and ys.max() == pytest.approx(1.26, abs=res)
    # between camera and wall, on the optical axis: free
    on_axis = (np.abs(Y) < res) & (X > 0.2) & (X < d - 0.1)
    assert on_axis.any() and np.all(tri[on_axis] == 0)
    # behind the wall: nothing known
    assert not g.known()[X > d + res].any()
    # the camera path is the camera position
    assert g.trajectory.tolist() == [[0.0, 0.0]]


def test_points_above_the_robot_height_are_ignored_and_floor_points_are_free():
    f = _wall_frame(2.0, cam_height=0.5)
    # the wall exists only above 1.2 m: the pixels below show a floor far away (free), the ones
    # above a wall the robot passes under (ignored)
    v = np.arange(f.depth.shape[0])
    height = 0.5 - (v - f.intrinsics.cy) / f.intrinsics.fy * 2.0
    cfg = OccupancyConfig(pixel_stride=1, min_height=0.05, max_height=1.0, min_hits=1)
    g_all = occupancy_from_frames([f], cfg)
    assert (g_all.trinary() == 100).any()
    high = f.depth.copy()
    high[height < 1.2] = 0.0
    g_high = occupancy_from_frames([DepthView(high, f.intrinsics.K, f.T_world_cam)], cfg)
    assert not (g_high.trinary() == 100).any()
    # a floor seen at z = 0 (the lower half of the image) ends its rays free
    floor = np.zeros_like(f.depth)
    rows = v > f.intrinsics.cy + 1
    floor[rows] = (0.5 * f.intrinsics.fy / (v[rows] - f.intrinsics.cy))[:, None]
    g_floor = occupancy_from_frames([DepthView(floor, f.intrinsics.K, f.T_world_cam)], cfg)
    assert (g_floor.trinary() == 0).any() and not (g_floor.trinary() == 100).any()


@pytest.fixture(scope="module")
def office(tmp_path_factory):
    from aom_torch.sim import generate_sequence

    seq = tmp_path_factory.mktemp("occ") / "office"
    generate_sequence(seq, scene="office", seed=0, num_frames=12, width=160, height=120, progress=False,
                      workers=1)
    return seq


def _gt_footprints(gt: dict, X: np.ndarray, Y: np.ndarray, tol: float) -> np.ndarray:
    """Cells within ``tol`` of a ground-truth object's or clutter item's box (seen from above)."""
    out = np.zeros(X.shape, dtype=bool)
    for o in gt["objects"] + gt["clutter"]:
        c, sz = np.asarray(o["box"]["center"]), np.asarray(o["box"]["size"])
        yaw = float(o["box"].get("yaw", 0.0)) if o["class"] == "stairway" else 0.0
        hx = abs(np.cos(yaw)) * sz[0] / 2 + abs(np.sin(yaw)) * sz[1] / 2
        hy = abs(np.sin(yaw)) * sz[0] / 2 + abs(np.cos(yaw)) * sz[1] / 2
        out |= (np.abs(X - c[0]) < hx + tol) & (np.abs(Y - c[1]) < hy + tol)
    return out


@pytest.mark.parametrize("mode, wall_m", [("scan", 0.5), ("rays", 1.5)])
def test_the_walls_of_a_simulated_room_land_where_its_ground_truth_puts_them(office, mode, wall_m):
    gt = json.loads((office / "groundtruth.json").read_text())
    W, L, _ = gt["room"]["size"]             # the room spans [0, W] x [0, L]; walls' inner faces
    g = occupancy_from_sequence(office, OccupancyConfig(pixel_stride=2, mode=mode))
    tri = g.trinary()
    X, Y = g.cell_centers()
    tol = 0.1
    outside = (X < -tol) | (Y < -tol) | (X > W + tol) | (Y > L + tol)
    assert not outside[tri >= 0].any()       # nothing seen behind a wall
    occ = tri == 100
    assert occ.sum() > 50
    walls = {"x=0": np.abs(X) < tol, "x=W": np.abs(X - W) < tol, "y=0": np.abs(Y) < tol, "y=L": np.abs(Y - L) < tol}
    near_wall = np.logical_or.reduce(list(walls.values()))
    # every obstacle is a wall or lies on the footprint of an object or clutter item of the ground truth
    assert (near_wall | _gt_footprints(gt, X, Y, tol))[occ].mean() > 0.9
    # and a wall in view is found along a good length (cells of 5 cm; the scan sees less of the
    # walls: furniture in front of them stops its rays)
    assert max((m & occ).sum() * g.resolution for m in walls.values()) > wall_m


def test_the_virtual_scan_equals_a_loop_over_its_direction_bins():
    rng = np.random.default_rng(5)
    cam = np.array([0.3, -0.2])
    for n in (1, 5, 300):
        ends = rng.uniform(-3, 3, (n, 2))
        obst = rng.random(n) < 0.5
        step = 0.05
        got_e, got_o = virtual_scan(cam, ends, obst, step)
        want = {}
        for e, o in zip(ends, obst):                      # per bin: nearest obstacle, else farthest floor
            rel = e - cam
            b = int(np.floor((np.arctan2(rel[1], rel[0]) + np.pi) / step))
            r = float(np.hypot(*rel))
            key = (0 if o else 1, r if o else -r)
            if b not in want or key < want[b][0]:
                want[b] = (key, tuple(e), bool(o))
        assert sorted((tuple(e), bool(o)) for e, o in zip(got_e, got_o)) == sorted((w[1], w[2]) for w in want.values())


def test_map_server_files_parse_and_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    hits = rng.integers(0, 4, (7, 11))
    misses = rng.integers(0, 4, (7, 11))
    hits[6, 10], misses[6, 10] = 5, 0        # top-right cell: occupied
    hits[0, 0], misses[0, 0] = 0, 0          # bottom-left cell: unknown
    g = OccupancyGrid(hits, misses, 0.1, (-1.25, 2.5))
    pgm, yml = write_map_server(g, tmp_path / "maps" / "room")
    assert pgm.name == "room.pgm" and yml.name == "room.yaml"
    doc = yaml.safe_load(yml.read_text())
    assert doc["image"] == "room.pgm" and doc["resolution"] == pytest.approx(0.1)
    assert doc["origin"] == pytest.approx([-1.25, 2.5, 0.0])
    assert doc["negate"] == 0 and doc["occupied_thresh"] == 0.65 and doc["free_thresh"] == 0.196
    raw = pgm.read_bytes()
    assert raw.startswith(b"P5\n")
    body = raw[-7 * 11:]
    assert body[10] == OCCUPIED_PIXEL          # first image row is the top of the map
    assert body[6 * 11] == UNKNOWN_PIXEL        # last image row starts with the bottom-left cell
    assert set(body) <= {FREE_PIXEL, OCCUPIED_PIXEL, UNKNOWN_PIXEL}
    data, res, origin = read_map_server(yml)
    assert res == pytest.approx(0.1) and origin == pytest.approx((-1.25, 2.5, 0.0))
    np.testing.assert_array_equal(data, g.trinary())


def test_bad_map_files_and_settings_are_refused_with_a_named_input(tmp_path):
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\n")
    with pytest.raises(InputError, match="m.yaml.*needs the keys"):
        read_map_server(tmp_path / "m.yaml")
    g = OccupancyGrid(np.ones((2, 2)), np.zeros((2, 2)), 0.05, (0, 0))
    _, yml = write_map_server(g, tmp_path / "t")
    (tmp_path / "t.pgm").write_bytes(b"P5\n2 2\n255\n\x00")
    with pytest.raises(InputError, match="t.pgm.*needs 4"):
        read_map_server(yml)
    with pytest.raises(InputError, match="resolution"):
        OccupancyConfig(resolution=0)
    with pytest.raises(InputError, match="max_height"):
        OccupancyConfig(min_height=1.0, max_height=0.5)
    with pytest.raises(InputError, match="up axis"):
        plane_axes("w")
    with pytest.raises(InputError, match="no frame with a camera pose"):
        occupancy_from_frames([DepthView(np.zeros((4, 4), np.float32), np.eye(3), None)])


def test_the_map_plane_follows_the_up_axis():
    # the same wall in a world whose up axis is y (x, y, z) -> (z, x, y): the grid is the same
    f = _wall_frame(2.0)
    P = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=float)   # world z-up -> world y-up coordinates
    T = f.T_world_cam.copy()
    T[:3, :3] = P @ T[:3, :3]
    T[:3, 3] = P @ T[:3, 3]
    cfg = OccupancyConfig(pixel_stride=1, min_hits=1)
    g_z = occupancy_from_frames([f], cfg)
    g_y = occupancy_from_frames([DepthView(f.depth, f.intrinsics.K, T)], OccupancyConfig(pixel_stride=1, min_hits=1,
                                                                                         up_axis="y"))
    # up y: the map's (x, y) are the world's (z, x), i.e. the original (x, y)
    assert plane_axes("y")[:2] == (2, 0)
    np.testing.assert_array_equal(g_z.trinary(), g_y.trinary())
    assert g_z.origin == pytest.approx(g_y.origin)


def test_poses_from_a_trajectory_file_give_the_grid_of_the_sequences_own_poses(office, tmp_path):
    import shutil

    seq = tmp_path / "no_gt"
    shutil.copytree(office, seq)
    (seq / "groundtruth.txt").rename(tmp_path / "trajectory.txt")     # e.g. aom map's odometry poses
    cfg = OccupancyConfig(pixel_stride=4)
    ref = occupancy_from_sequence(office, cfg)
    with pytest.raises(InputError, match="no frame with a camera pose"):
        occupancy_from_sequence(seq, cfg)
    g = occupancy_from_sequence(seq, cfg, poses_file=tmp_path / "trajectory.txt")
    np.testing.assert_array_equal(g.hits, ref.hits)
    np.testing.assert_array_equal(g.misses, ref.misses)
    assert g.origin == ref.origin
