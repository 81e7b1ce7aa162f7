import numpy as np
import open3d as o3d
import pytest

from aom_torch.core.errors import InputError
from aom_torch.io.ply import read_ply, write_ply


def test_written_ply_opens_in_open3d_with_the_same_points(tmp_path):
    pts = np.random.default_rng(0).uniform(size=(100, 3)).astype(np.float32)
    write_ply(tmp_path / "a.ply", pts, weights=np.arange(100.0))
    pc = o3d.io.read_point_cloud(str(tmp_path / "a.ply"))
    np.testing.assert_allclose(np.asarray(pc.points), pts, atol=1e-7)
    back, props = read_ply(tmp_path / "a.ply")
    np.testing.assert_allclose(back, pts, atol=1e-7)
    np.testing.assert_allclose(props["weight"], np.arange(100.0))


def test_ascii_ply_written_by_open3d_is_read(tmp_path):
    pts = np.random.default_rng(1).uniform(size=(20, 3))
    o3d.io.write_point_cloud(str(tmp_path / "b.ply"), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)),
                             write_ascii=True)
    back, _ = read_ply(tmp_path / "b.ply")
    np.testing.assert_allclose(back, pts, atol=1e-6)


def test_truncated_ply_names_the_file(tmp_path):
    write_ply(tmp_path / "c.ply", np.zeros((50, 3)))
    data = (tmp_path / "c.ply").read_bytes()
    (tmp_path / "c.ply").write_bytes(data[:-40])
    with pytest.raises(InputError, match=r"c.ply: PLY is truncated"):
        read_ply(tmp_path / "c.ply")
    (tmp_path / "d.ply").write_bytes(b"not a ply")
    with pytest.raises(InputError, match="not a PLY"):
        read_ply(tmp_path / "d.ply")
