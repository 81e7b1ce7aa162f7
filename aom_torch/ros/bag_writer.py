"""Write a TUM RGB-D folder (e.g. a simulated sequence) as a ROS 1 bag or a ROS 2 bag.

What is written (topic names are :class:`BagTopics`; each message stamped with its frame's
TUM timestamp, header stamp and bag time alike):

* ``sensor_msgs/Image`` colour (``rgb8`` by default; ``bgr8``, ``rgba8``, ``bgra8``, ``mono8``);
* ``sensor_msgs/Image`` depth, registered to the colour image: ``32FC1`` metres by default
  (bit-exact: the float32 metres :func:`~aom_torch.io.images.read_depth` gives), or ``16UC1``
  millimetres (ROS convention; rounds to 1 mm);
* ``sensor_msgs/CameraInfo`` from ``SEQ/camera.yaml`` (else the Kinect default), one per frame;
* camera poses from ``groundtruth.txt`` on ``/tf`` (``world`` -> camera optical frame, or
  ``world`` -> ``base_link`` on ``/tf`` plus a fixed ``base_link`` -> camera on ``/tf_static``
  when a ``mount`` is given), or as ``nav_msgs/Odometry`` / ``geometry_msgs/PoseStamped`` on a
  pose topic.

Formats: ``"ros1"`` (a ``.bag`` file, ROS 1 Noetic types), ``"sqlite3"`` and ``"mcap"`` (a ROS 2
bag folder with ``metadata.yaml``, ROS 2 Humble types). The bag is written under a temporary
name beside ``out`` and renamed when complete, so a failed run leaves nothing that looks
finished.

The knobs that make a bag *wrong* on purpose (``info_size``, ``omit``, ``depth_encoding`` with
``depth_units``) exist for the tests of :class:`aom_torch.io.rosbag.BagSequence`'s errors.

Example:
    >>> from aom_torch.ros.bag_writer import write_tum_bag      # doctest: +SKIP
    >>> write_tum_bag("seq_default", "seq_default.mcap.d", fmt="mcap")  # doctest: +SKIP
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path
from typing import Literal, Optional, Sequence

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.geometry import invert_rigid, pose_from_tum, pose_to_tum
from aom_torch.core.types import CameraIntrinsics

__all__ = ["BagFormat", "BagTopics", "stamp_to_ns", "write_tum_bag"]

BagFormat = Literal["ros1", "sqlite3", "mcap"]
RGB_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
DEPTH_ENCODINGS = ("32FC1", "16UC1")
#: tf2_msgs/TFMessage.msg, as in ROS 1 Noetic.
TF_MESSAGE_MSG = "geometry_msgs/TransformStamped[] transforms\n"


@dataclass(frozen=True)
class BagTopics:
    """Topic names written (the RealSense ROS driver's names)."""

    rgb: str = "/camera/color/image_raw"
    depth: str = "/camera/aligned_depth_to_color/image_raw"
    info: str = "/camera/color/camera_info"


def stamp_to_ns(t: float) -> int:
    """Integer nanoseconds of a stamp, exact for the decimal text the stamp was parsed from.

    ``int(t * 1e9)`` is off by hundreds of nanoseconds at 1e9 s; the shortest ``repr`` of a float
    parsed from ``"1305031102.175304"`` is that text, so going through :class:`~decimal.Decimal`
    gives exactly 1305031102175304000, and ``ns / 10**9`` (correctly rounded int division) gives
    back the same float.

    >>> stamp_to_ns(1305031102.175304), stamp_to_ns(1305031102.175304) / 10**9 == 1305031102.175304
    (1305031102175304000, True)
    """
    return int((Decimal(repr(float(t))) * 1_000_000_000).to_integral_value())


def _typestore(fmt: BagFormat):
    from rosbags.typesys import Stores, get_typestore

    if fmt != "ros1":
        return get_typestore(Stores.ROS2_HUMBLE)
    from rosbags.typesys import get_types_from_msg

    ts = get_typestore(Stores.ROS1_NOETIC)  # Noetic's store has no tf2_msgs: add TFMessage (ROS 1 text)
    ts.register(get_types_from_msg(TF_MESSAGE_MSG, "tf2_msgs/msg/TFMessage"))
    return ts


class _Msgs:
    """Builds messages with one typestore (ROS 1 headers carry ``seq``)."""

    def __init__(self, fmt: BagFormat):
        self.ros1 = fmt == "ros1"
        self.ts = _typestore(fmt)
        self.T = self.ts.types

    def header(self, ns: int, frame_id: str):
        stamp = self.T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        if self.ros1:
            return self.T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame_id)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def image(self, ns: int, frame_id: str, arr: np.ndarray, encoding: str):
        h, w = arr.shape[:2]
        data = np.ascontiguousarray(arr).view(np.uint8).reshape(-1)
        return self.T["sensor_msgs/msg/Image"](header=self.header(ns, frame_id), height=h, width=w,
                                               encoding=encoding, is_bigendian=0, step=data.size // h, data=data)

    def camera_info(self, ns: int, frame_id: str, k: CameraIntrinsics, size: tuple[int, int]):
        K = np.array([k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1], dtype=np.float64)
        R = np.eye(3).reshape(-1)
        P = np.array([k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1, 0], dtype=np.float64)
        roi = self.T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        mats = {"D": np.zeros(5), "K": K, "R": R, "P": P}
        if not self.ros1:
            mats = {key.lower(): v for key, v in mats.items()}
        return self.T["sensor_msgs/msg/CameraInfo"](header=self.header(ns, frame_id), width=size[0], height=size[1],
                                                    distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi,
                                                    **mats)

    def pose(self, T: np.ndarray):
        T = np.asarray(T, dtype=np.float64)
        tq = T if T.shape == (7,) else pose_to_tum(T)
        return self.T["geometry_msgs/msg/Pose"](
            position=self.T["geometry_msgs/msg/Point"](x=tq[0], y=tq[1], z=tq[2]),
            orientation=self.T["geometry_msgs/msg/Quaternion"](x=tq[3], y=tq[4], z=tq[5], w=tq[6]))

    def transform(self, ns: int, parent: str, child: str, T: np.ndarray):
        """``T``: ``(4, 4)``, or ``(7,)`` TUM values written as they are (no round trip)."""
        T = np.asarray(T, dtype=np.float64)
        tq = T if T.shape == (7,) else pose_to_tum(T)
        tf = self.T["geometry_msgs/msg/Transform"](
            translation=self.T["geometry_msgs/msg/Vector3"](x=tq[0], y=tq[1], z=tq[2]),
            rotation=self.T["geometry_msgs/msg/Quaternion"](x=tq[3], y=tq[4], z=tq[5], w=tq[6]))
        return self.T["geometry_msgs/msg/TransformStamped"](header=self.header(ns, parent), child_frame_id=child,
                                                            transform=tf)

    def tf_message(self, transforms: list):
        return self.T["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def serialize(self, msg, msgtype: str) -> bytes:
        return self.ts.serialize_ros1(msg, msgtype) if self.ros1 else self.ts.serialize_cdr(msg, msgtype)


def _encode_rgb(rgb: np.ndarray, encoding: str) -> np.ndarray:
    if encoding == "rgb8":
        return rgb
    if encoding == "bgr8":
        return rgb[..., ::-1]
    alpha = np.full(rgb.shape[:2] + (1,), 255, dtype=np.uint8)
    if encoding == "rgba8":
        return np.concatenate([rgb, alpha], axis=2)
    if encoding == "bgra8":
        return np.concatenate([rgb[..., ::-1], alpha], axis=2)
    # mono8: ITU-R 601 luma, as cv2.COLOR_RGB2GRAY
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)


def _encode_depth(raw: np.ndarray, depth_scale: float, encoding: str, units: float) -> np.ndarray:
    """Depth image of ``encoding`` from raw TUM values; ``units`` = stored value per metre."""
    metres = raw.astype(np.float32) / np.float32(depth_scale)  # the exact float32 read_depth gives
    if encoding == "32FC1":
        return metres if units == 1.0 else (metres * np.float32(units)).astype(np.float32)
    return np.clip(np.rint(metres.astype(np.float64) * units), 0, 65535).astype(np.uint16)


def rename_bag_folder(tmp: Path, out: Path) -> None:
    """Move a ROS 2 bag folder written at ``tmp`` to ``out``: rosbags names the storage file after
    the folder and records that name in ``metadata.yaml``, so both follow the new name."""
    for f in tmp.iterdir():
        if f.name.startswith(tmp.name):
            f.rename(tmp / (out.name + f.name[len(tmp.name):]))
    meta = tmp / "metadata.yaml"
    meta.write_text(meta.read_text().replace(tmp.name, out.name))
    tmp.rename(out)


def write_tum_bag(seq_dir: PathLike, out: PathLike, fmt: BagFormat = "mcap", *, topics: BagTopics = BagTopics(),
                  rgb_encoding: str = "rgb8", depth_encoding: str = "32FC1", depth_units: Optional[float] = None,
                  depth_scale: float = 5000.0, world_frame: str = "world",
                  camera_frame: str = "camera_color_optical_frame", mount: Optional[np.ndarray] = None,
                  body_frame: str = "base_link", pose_topic: Optional[str] = None,
                  pose_type: Literal["odometry", "pose"] = "odometry", info_size: Optional[tuple[int, int]] = None,
                  omit: Sequence[str] = (), max_frames: Optional[int] = None, overwrite: bool = False) -> Path:
    """Write the TUM folder ``seq_dir`` as a bag at ``out``; returns ``out``.

    Args:
        seq_dir: TUM folder (``rgb.txt``, ``depth.txt``, ``groundtruth.txt``, ``camera.yaml``).
        out: ``.bag`` file for ``"ros1"``; bag folder for ``"sqlite3"`` / ``"mcap"``.
        fmt: ``"ros1"``, ``"sqlite3"`` or ``"mcap"``.
        rgb_encoding: one of ``rgb8 bgr8 rgba8 bgra8 mono8``.
        depth_encoding: ``32FC1`` (metres, exact) or ``16UC1`` (millimetres).
        depth_units: stored depth value per metre; default 1 for ``32FC1``, 1000 for ``16UC1``
            (another value writes a non-standard bag, for the error tests).
        mount: ``(4, 4)`` body-to-camera transform: poses go out as ``world -> body_frame`` on
            ``/tf`` and ``body_frame -> camera_frame`` once on ``/tf_static``; None: ``world ->
            camera_frame`` directly.
        pose_topic: write poses on this topic (``nav_msgs/Odometry`` or, with
            ``pose_type="pose"``, ``geometry_msgs/PoseStamped``) instead of ``/tf``.
        info_size: ``(width, height)`` written in CameraInfo (default: the image size).
        omit: any of ``"rgb" "depth" "info" "poses"`` to leave out.
        max_frames: write only the first frames of the sequence.
        overwrite: replace an existing ``out``.

    Raises:
        InputError: a bad argument, an unreadable TUM folder, or ``out`` existing.
    """
    from aom_torch.io.images import read_depth_raw, read_rgb
    from aom_torch.io.intrinsics import resolve_intrinsics
    from aom_torch.io.tum import TumSequence
    from aom_torch.ros import require_rosbags

    require_rosbags()
    if fmt not in ("ros1", "sqlite3", "mcap"):
        raise InputError(f"bag format must be ros1, sqlite3 or mcap, got {fmt!r}")
    if rgb_encoding not in RGB_ENCODINGS:
        raise InputError(f"rgb_encoding must be one of {', '.join(RGB_ENCODINGS)}, got {rgb_encoding!r}")
    if depth_encoding not in DEPTH_ENCODINGS:
        raise InputError(f"depth_encoding must be one of {', '.join(DEPTH_ENCODINGS)}, got {depth_encoding!r}")
    units = float(depth_units) if depth_units is not None else (1.0 if depth_encoding == "32FC1" else 1000.0)
    seq = TumSequence(seq_dir, depth_scale=depth_scale)
    n = len(seq) if max_frames is None else min(len(seq), int(max_frames))
    out = Path(out)
    if (fmt == "ros1") != (out.suffix.lower() == ".bag"):
        raise InputError("a ROS 1 bag is a .bag file and a ROS 2 bag a folder (not named .bag); "
                         f"got {out.name!r} for format {fmt}", out)
    if out.exists():
        if not overwrite:
            raise InputError("bag exists already (pass overwrite=True to replace it)", out)
        shutil.rmtree(out) if out.is_dir() else out.unlink()
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()
    m = _Msgs(fmt)
    try:
        _write(seq, n, tmp, fmt, m, topics, rgb_encoding, depth_encoding, units, world_frame, camera_frame, mount,
               body_frame, pose_topic, pose_type, info_size, set(omit), read_rgb, read_depth_raw,
               resolve_intrinsics)
        if fmt != "ros1":
            rename_bag_folder(tmp, out)
        else:
            tmp.rename(out)
    except BaseException:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True) if tmp.is_dir() else tmp.unlink()
        raise
    return out


def _write(seq, n, path, fmt, m: _Msgs, topics, rgb_encoding, depth_encoding, units, world_frame, camera_frame,
           mount, body_frame, pose_topic, pose_type, info_size, omit, read_rgb, read_depth_raw, resolve_intrinsics):
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer as Writer1

        writer = Writer1(path)
        add = lambda topic, typ: writer.add_connection(topic, typ, typestore=m.ts)  # noqa: E731
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer as Writer2

        plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
        add = lambda topic, typ: writer.add_connection(topic, typ, typestore=m.ts)  # noqa: E731

    IMG, INFO, TF = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "tf2_msgs/msg/TFMessage"
    odom_type = "nav_msgs/msg/Odometry" if pose_type == "odometry" else "geometry_msgs/msg/PoseStamped"
    track = seq.groundtruth
    with writer:
        c_rgb = None if "rgb" in omit else add(topics.rgb, IMG)
        c_depth = None if "depth" in omit else add(topics.depth, IMG)
        c_info = None if "info" in omit else add(topics.info, INFO)
        c_tf = c_static = c_pose = None
        if "poses" not in omit and track is not None:
            if pose_topic:
                c_pose = add(pose_topic, odom_type)
            else:
                c_tf = add("/tf", TF)
                if mount is not None:
                    c_static = add("/tf_static", TF)

        # poses first, at their own stamps (a TF buffer sees them before the images)
        first_ns = stamp_to_ns(seq.frame_info(0).timestamp)
        if c_static is not None:
            msg = m.tf_message([m.transform(first_ns, body_frame, camera_frame, np.asarray(mount, dtype=np.float64))])
            writer.write(c_static, first_ns, m.serialize(msg, TF))
        mount_inv = None if mount is None else invert_rigid(np.asarray(mount, dtype=np.float64))
        if track is not None and (c_tf is not None or c_pose is not None):
            for t, p in zip(track.timestamps, track.poses):
                ns = stamp_to_ns(float(t))
                T = pose_from_tum(p)
                if c_pose is not None:
                    if pose_type == "odometry":
                        T_ = m.T
                        cov = np.zeros(36)
                        twist = T_["geometry_msgs/msg/TwistWithCovariance"](
                            twist=T_["geometry_msgs/msg/Twist"](
                                linear=T_["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                angular=T_["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)), covariance=cov)
                        msg = T_["nav_msgs/msg/Odometry"](
                            header=m.header(ns, world_frame), child_frame_id=camera_frame,
                            pose=T_["geometry_msgs/msg/PoseWithCovariance"](pose=m.pose(p), covariance=cov),
                            twist=twist)
                    else:
                        msg = m.T["geometry_msgs/msg/PoseStamped"](header=m.header(ns, world_frame), pose=m.pose(p))
                    writer.write(c_pose, ns, m.serialize(msg, odom_type))
                else:
                    if mount_inv is not None:
                        msg = m.tf_message([m.transform(ns, world_frame, body_frame, T @ mount_inv)])
                    else:
                        msg = m.tf_message([m.transform(ns, world_frame, camera_frame, p)])
                    writer.write(c_tf, ns, m.serialize(msg, TF))

        for i in range(n):
            info = seq.frame_info(i)
            rgb = read_rgb(seq.path / info.rgb.filename)
            h, w = rgb.shape[:2]
            ns = stamp_to_ns(info.timestamp)
            if c_rgb is not None:
                msg = m.image(ns, camera_frame, _encode_rgb(rgb, rgb_encoding), rgb_encoding)
                writer.write(c_rgb, ns, m.serialize(msg, IMG))
            if c_depth is not None:
                raw = read_depth_raw(seq.path / info.depth.filename)
                dns = stamp_to_ns(info.depth.timestamp)
                msg = m.image(dns, camera_frame, _encode_depth(raw, seq.depth_scale, depth_encoding, units),
                              depth_encoding)
                writer.write(c_depth, dns, m.serialize(msg, IMG))
            if c_info is not None:
                k = resolve_intrinsics(seq.path, width=w, height=h)
                msg = m.camera_info(ns, camera_frame, k, info_size or (w, h))
                writer.write(c_info, ns, m.serialize(msg, INFO))
