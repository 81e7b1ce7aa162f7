"""ROS 1 bags, ROS 2 bags (sqlite3 or MCAP storage) and bare ``.mcap`` / ``.db3`` files as RGB-D sequences.

Read with the pure-Python ``rosbags`` library (``AnyReader``); no ROS installation is needed.
:class:`BagSequence` behaves like :class:`~aom_torch.io.tum.TumSequence`: lazy frames,
``timestamps``, ``validate()``, ``intrinsics_for()``.

Stages:
    1. list the bag's topics; take the colour and depth ``sensor_msgs/Image`` (or
       ``CompressedImage``) topics, the ``sensor_msgs/CameraInfo`` topic and the pose source
       named by the caller, else the only candidate of each kind (an image topic is colour or
       depth by the encoding of its first message), else an error listing the candidates;
    2. one pass over those topics: every image header is checked (encoding, size, step) and its
       stamp kept; the first CameraInfo gives the intrinsics; ``/tf`` + ``/tf_static``
       (``tf2_msgs/TFMessage``, or ROS 1 ``tf/tfMessage``) or a ``nav_msgs/Odometry`` /
       ``geometry_msgs/PoseStamped`` topic give the poses;
    3. colour and depth are associated by header stamp as TUM's ``associate.py`` does
       (:func:`~aom_torch.io.tum.associate`, ``max_dt``); the frame time is the colour stamp;
    4. a frame's pose is the chain ``world -> ... -> camera`` of the tf tree at that time, each
       moving link interpolated as TUM ground truth is (linear translation, slerp);
    5. a frame's two images are read from the bag when the frame is asked for.

Notes:
    * Encodings: colour ``rgb8 bgr8 rgba8 bgra8 mono8`` (alpha dropped, grey repeated); depth
      ``16UC1`` / ``mono16`` (millimetres, ``depth_scale`` = 1000 per metre, ROS REP 118) and
      ``32FC1`` (metres; NaN = invalid); big-endian data is byte-swapped. Compressed colour (JPEG,
      PNG) and ``compressedDepth`` PNG (16UC1) are decoded with OpenCV.
    * The depth image must be registered to the colour image (same size and camera; e.g. the
      RealSense ``aligned_depth_to_color`` topic): the colour CameraInfo is used for both.
    * The camera frame is the colour image's ``header.frame_id`` unless given; it must be the
      *optical* frame (z forward, x right, y down), as DESIGN.md's camera convention. The world
      frame is the root of the tf tree above the camera unless given.
    * A pose topic (``Odometry`` / ``PoseStamped`` / ``PoseWithCovarianceStamped`` /
      ``TransformStamped``) is taken as camera-to-world of the optical frame as it is.
    * Intrinsics: an explicit ``intrinsics_file`` wins over the CameraInfo topic; without
      either, the Kinect default scaled to the image size (as for a TUM folder).
    * Errors are :class:`~aom_torch.core.errors.InputError` with one line ``BAG: TOPIC: what``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator, NamedTuple, Optional

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.io._frames import IndexedFrames
from aom_torch.core.geometry import pose_from_tum
from aom_torch.core.types import CameraIntrinsics, Frame, sanitize_depth
from aom_torch.io.tum import PoseTrack, _pose_at, associate

__all__ = ["BagFrameInfo", "BagSequence", "ImageRef", "is_bag_path", "BAG_SUFFIXES"]

BAG_SUFFIXES = (".bag", ".mcap", ".db3")
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
TF_TYPES = (TF, "tf/msg/tfMessage")  # tf/tfMessage: ROS 1 bags before tf2 (e.g. the TUM RGB-D bags)
POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped",
              "geometry_msgs/msg/PoseWithCovarianceStamped", "geometry_msgs/msg/TransformStamped")
#: colour encoding -> (bytes per pixel, channel order giving RGB)
RGB_ENCODINGS: dict[str, tuple[int, Optional[tuple[int, ...]]]] = {
    "rgb8": (3, (0, 1, 2)), "bgr8": (3, (2, 1, 0)), "rgba8": (4, (0, 1, 2)), "bgra8": (4, (2, 1, 0)),
    "mono8": (1, None), "8UC3": (3, (2, 1, 0)),  # 8UC3 is OpenCV's BGR (cv_bridge)
}
#: depth encoding -> (numpy dtype, metres per value: None = divide by depth_scale)
DEPTH_ENCODINGS: dict[str, tuple[str, bool]] = {"16UC1": ("u2", True), "mono16": ("u2", True), "32FC1": ("f4", False)}


def is_bag_path(path: PathLike) -> bool:
    """True for a ``.bag`` / ``.mcap`` / ``.db3`` file or a ROS 2 bag folder (``metadata.yaml``)."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.suffix.lower() in BAG_SUFFIXES


class ImageRef(NamedTuple):
    """Where one image message is in the bag, and its checked header."""

    stamp: float  # header stamp, seconds
    bag_ns: int  # bag (log) time, to read the message again
    stamp_ns: int
    width: int
    height: int
    encoding: str


class BagFrameInfo(NamedTuple):
    """What is known about a frame without decoding its images."""

    index: int
    timestamp: float
    rgb: ImageRef
    depth: ImageRef
    pose: Optional[np.ndarray]  # (4, 4) camera-to-world, or None


class _Link(NamedTuple):
    parent: str
    static: Optional[np.ndarray]  # (7,) TUM values of a /tf_static link
    track: Optional[PoseTrack]  # moving link


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _sec(ns: int) -> float:
    return ns / 1_000_000_000  # int / int: correctly rounded, so "1305031102.175304" round-trips


def _tum(translation: Any, rotation: Any) -> np.ndarray:
    return np.array([translation.x, translation.y, translation.z, rotation.x, rotation.y, rotation.z, rotation.w],
                    dtype=np.float64)


def _frame_name(name: str) -> str:
    return name[1:] if name.startswith("/") else name


def _track(samples: list[tuple[int, np.ndarray]]) -> PoseTrack:
    """Sorted by stamp; a repeated stamp keeps the last sample."""
    by_stamp: dict[int, np.ndarray] = {}
    for ns, v in samples:
        by_stamp[ns] = v
    keys = sorted(by_stamp)
    return PoseTrack(np.array([_sec(k) for k in keys], dtype=np.float64),
                     np.array([by_stamp[k] for k in keys], dtype=np.float64).reshape(-1, 7),
                     np.arange(len(keys), dtype=np.int64))


class BagSequence(IndexedFrames):
    """A ROS bag (ROS 1 ``.bag``, ROS 2 folder, ``.mcap`` or ``.db3`` file) as a lazy sequence of frames.

    Args:
        path: the bag.
        rgb_topic, depth_topic, info_topic: topics to read; None = the only topic of that kind.
        pose_topic: an ``Odometry`` / ``PoseStamped`` / ``PoseWithCovarianceStamped`` /
            ``TransformStamped`` topic to take poses from instead of ``/tf``.
        world_frame, camera_frame: ends of the tf chain; None = the root of the tree above the
            camera, and the colour image's ``frame_id``.
        depth_scale: ``16UC1`` value per metre (ROS: millimetres, 1000).
        intrinsics_file: camera file that wins over the CameraInfo topic.
        max_dt: largest colour-depth stamp difference (s, strict), and the pose tolerance.
        require_poses: every frame must get a pose.
        max_pose_gap: longest gap between two samples of a moving tf link that is interpolated.

    Raises:
        InputError: not a bag, no or several candidate topics, a bad encoding or size, a
            CameraInfo for another image size, a tf tree without the camera frame.

    Example:
        >>> seq = BagSequence("run.mcap")   # doctest: +SKIP
        >>> seq.topics                       # doctest: +SKIP
        {'rgb': '/camera/color/image_raw', 'depth': ..., 'info': ..., 'poses': '/tf'}
    """

    def __init__(self, path: PathLike, rgb_topic: Optional[str] = None, depth_topic: Optional[str] = None,
                 info_topic: Optional[str] = None, pose_topic: Optional[str] = None,
                 world_frame: Optional[str] = None, camera_frame: Optional[str] = None,
                 depth_scale: float = 1000.0, intrinsics_file: Optional[PathLike] = None, max_dt: float = 0.02,
                 require_poses: bool = False, max_pose_gap: float = 0.5) -> None:
        from aom_torch.ros import require_rosbags

        require_rosbags()
        self.path = Path(path)
        if not self.path.exists():
            raise InputError("bag is missing", self.path)
        if not is_bag_path(self.path):
            raise InputError("not a bag: expected a .bag, .mcap or .db3 file or a ROS 2 bag folder with "
                             "metadata.yaml", self.path)
        if not (isinstance(depth_scale, (int, float)) and depth_scale > 0 and np.isfinite(depth_scale)):
            raise InputError(f"depth_scale must be a finite number > 0, got {depth_scale!r}", self.path)
        if not (max_dt >= 0 and max_pose_gap >= 0):
            raise InputError(f"max_dt and max_pose_gap must be >= 0, got {max_dt!r}, {max_pose_gap!r}", self.path)
        self.depth_scale = float(depth_scale)
        self.max_dt = float(max_dt)
        self.max_pose_gap = float(max_pose_gap)
        self._reader: Any = None

        reader = self._open()
        try:
            self._scan(reader, rgb_topic, depth_topic, info_topic, pose_topic, world_frame, camera_frame)
        except InputError:
            raise
        except Exception as exc:  # a damaged chunk or index met while reading the messages
            raise self._corrupt(exc) from None
        finally:
            try:
                self.close()
            except Exception:
                self._reader = None

        pairs = associate([r.stamp for r in self._rgb], [d.stamp for d in self._depth], self.max_dt)
        if not pairs:
            raise self._error(self.rgb_topic, f"no colour image has a depth image on {self.depth_topic} within "
                                              f"{self.max_dt} s")
        infos = []
        for k, (i, j) in enumerate(pairs):
            t = self._rgb[i].stamp
            pose = self._pose_at(t)
            if pose is None and require_poses:
                raise self._error(self.pose_source or self.rgb_topic,
                                  f"frame at {t!r} has no pose (require_poses=True)")
            infos.append(BagFrameInfo(k, t, self._rgb[i], self._depth[j], pose))
        self._infos = infos

        from aom_torch.io.intrinsics import find_intrinsics_file, load_intrinsics

        self.intrinsics_file = find_intrinsics_file(None, intrinsics_file)
        if self.intrinsics_file is not None:
            self._intrinsics: Optional[CameraIntrinsics] = load_intrinsics(self.intrinsics_file)
            self.intrinsics_for(self._rgb[0].width, self._rgb[0].height)

    # ------------------------------------------------------------------ opening and scanning

    def _corrupt(self, exc: BaseException) -> InputError:
        """One line for whatever rosbags raised on a damaged file (sizes, chunks, indexes)."""
        msg = str(exc).splitlines()[0][:200] if str(exc) else ""
        return InputError(f"cannot read the bag ({type(exc).__name__}{': ' + msg if msg else ''})", self.path)

    def _error(self, topic: Optional[str], message: str) -> InputError:
        return InputError(f"{topic}: {message}" if topic else message, self.path)

    def _open(self):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        if self._reader is None:
            ros1 = self.path.suffix.lower() == ".bag"
            try:
                r = AnyReader([self.path],
                              default_typestore=get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE))
                r.open()
            except Exception as exc:  # AnyReaderError, OSError, struct errors, MemoryError on a corrupt size
                raise self._corrupt(exc) from None
            self._reader = r
        return self._reader

    def close(self) -> None:
        """Close the bag (it is opened again when a frame is read)."""
        if self._reader is not None:
            try:
                self._reader.close()
            finally:
                self._reader = None

    def __enter__(self) -> "BagSequence":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - interpreter shutdown order varies
        try:
            self.close()
        except Exception:
            pass

    def _deserialize(self, reader: Any, raw: bytes, conn: Any, topic: str) -> Any:
        try:
            return reader.deserialize(raw, conn.msgtype)
        except Exception as exc:  # rosbags raises several kinds on a corrupt message
            raise self._error(topic, f"cannot decode a {conn.msgtype} message ({exc})") from None

    def _first(self, reader: Any, topic: str) -> Any:
        conns = self._topics[topic].connections
        for conn, _, raw in reader.messages(connections=conns):
            return self._deserialize(reader, raw, conn, topic)
        return None

    @staticmethod
    def _image_kind(msg: Any, msgtype: str) -> str:
        if msgtype == COMPRESSED:
            return "depth" if "compresseddepth" in msg.format.lower().replace(" ", "") else "rgb"
        if msg.encoding in DEPTH_ENCODINGS:
            return "depth"
        return "rgb" if msg.encoding in RGB_ENCODINGS else "other"

    def _choose(self, given: Optional[str], candidates: list[str], flag: str, what: str,
                allowed: tuple[str, ...]) -> Optional[str]:
        if given is not None:
            if given not in self._topics:
                raise self._error(given, f"no such topic in the bag (pass another {flag}; {what} topics: "
                                         f"{', '.join(candidates) or 'none'})")
            if self._topics[given].msgtype not in allowed:
                raise self._error(given, f"is {self._topics[given].msgtype}, expected {' or '.join(allowed)} "
                                         f"for {flag}")
            return given
        if len(candidates) == 1:
            return candidates[0]
        if not candidates:
            return None
        raise InputError(f"several {what} topics: {', '.join(candidates)}; choose one with {flag}", self.path)

    def _scan(self, reader: Any, rgb_topic: Optional[str], depth_topic: Optional[str], info_topic: Optional[str],
              pose_topic: Optional[str], world_frame: Optional[str], camera_frame: Optional[str]) -> None:
        self._topics = {name: info for name, info in reader.topics.items()}

        # 1. topics
        kinds: dict[str, str] = {}
        first_enc: dict[str, str] = {}
        for name, info in self._topics.items():
            if info.msgtype in (IMAGE, COMPRESSED) and info.msgcount:
                first = self._first(reader, name)
                kinds[name] = "other" if first is None else self._image_kind(first, info.msgtype)
                if first is not None:
                    first_enc[name] = first.format if info.msgtype == COMPRESSED else first.encoding
        listing = ", ".join(f"{n} ({i.msgtype}{', ' + first_enc[n] if n in first_enc else ''})"
                            for n, i in sorted(self._topics.items())) or "none"
        img_types = (IMAGE, COMPRESSED)
        rgb_c = sorted(n for n, k in kinds.items() if k == "rgb")
        depth_c = sorted(n for n, k in kinds.items() if k == "depth")
        self.rgb_topic = self._choose(rgb_topic, rgb_c, "--rgb-topic", "colour image", img_types)
        self.depth_topic = self._choose(depth_topic, depth_c, "--depth-topic", "depth image", img_types)
        if self.rgb_topic is None:
            raise InputError("no colour image topic (sensor_msgs/Image rgb8, bgr8, rgba8, bgra8 or mono8, or "
                             f"CompressedImage); topics: {listing}", self.path)
        if self.depth_topic is None:
            raise InputError(f"no depth image topic (sensor_msgs/Image 16UC1 or 32FC1); topics: {listing}",
                             self.path)
        info_c = sorted(n for n, i in self._topics.items() if i.msgtype == INFO)
        if info_topic is None and len(info_c) > 1:  # prefer the colour camera's own camera_info
            ns = self.rgb_topic.rsplit("/", 1)[0]
            own = [n for n in info_c if n.rsplit("/", 1)[0] == ns]
            info_c = own if len(own) == 1 else info_c
        self.info_topic = self._choose(info_topic, info_c, "--camera-info-topic", "CameraInfo", (INFO,))

        tf_topics = [n for n in ("/tf", "/tf_static") if n in self._topics and self._topics[n].msgtype in TF_TYPES]
        pose_c = sorted(n for n, i in self._topics.items() if i.msgtype in POSE_TYPES)
        self.pose_source: Optional[str] = None
        if pose_topic is not None:
            self.pose_source = self._choose(pose_topic, pose_c, "--pose-topic", "pose", POSE_TYPES)
            tf_topics = []
        elif not tf_topics:
            self.pose_source = self._choose(None, pose_c, "--pose-topic", "pose", POSE_TYPES)
        else:
            self.pose_source = "/tf"

        # 2. one pass
        wanted = [self.rgb_topic, self.depth_topic] + [t for t in (self.info_topic,) if t]
        wanted += tf_topics if self.pose_source == "/tf" else [t for t in (self.pose_source,) if t]
        conns = [c for t in wanted for c in self._topics[t].connections]
        rgb: list[ImageRef] = []
        depth: list[ImageRef] = []
        self._camera_info: Optional[tuple[Any, str]] = None
        links: dict[str, tuple[str, Optional[np.ndarray], list[tuple[int, np.ndarray]]]] = {}
        pose_samples: list[tuple[int, np.ndarray]] = []
        self._pose_frames: tuple[str, str] = ("", "")
        first_rgb_frame: Optional[str] = None
        first_depth_checked = False
        encodings: dict[str, str] = {}
        for conn, bag_ns, raw in reader.messages(connections=conns):
            topic = conn.topic
            if topic in (self.rgb_topic, self.depth_topic) and topic != self.info_topic:
                msg = self._deserialize(reader, raw, conn, topic)
                kind = "rgb" if topic == self.rgb_topic else "depth"
                ref = self._check_image(msg, conn.msgtype, bag_ns, topic, kind)
                first_enc = encodings.setdefault(topic, ref.encoding)
                if ref.encoding != first_enc:
                    raise self._error(topic, f"image at {ref.stamp!r} has encoding {ref.encoding!r} but the first "
                                             f"image has {first_enc!r}; one topic must keep one encoding")
                (rgb if kind == "rgb" else depth).append(ref)
                if kind == "rgb" and first_rgb_frame is None:
                    first_rgb_frame = _frame_name(msg.header.frame_id)
                if kind == "depth" and not first_depth_checked and conn.msgtype == IMAGE:
                    self._check_depth_values(self._decode_depth(msg, conn.msgtype, topic), ref.encoding, topic)
                    first_depth_checked = True
            elif topic == self.info_topic:
                if self._camera_info is None:
                    self._camera_info = (self._deserialize(reader, raw, conn, topic), topic)
            elif topic in tf_topics:
                msg = self._deserialize(reader, raw, conn, topic)
                for tr in msg.transforms:
                    parent, child = _frame_name(tr.header.frame_id), _frame_name(tr.child_frame_id)
                    if not parent or not child or parent == child:
                        raise self._error(topic, f"transform with frames {parent!r} -> {child!r}")
                    old = links.get(child)
                    if old is not None and old[0] != parent:
                        raise self._error(topic, f"frame {child!r} has two parents, {old[0]!r} and {parent!r} "
                                                 "(not a tree)")
                    v = _tum(tr.transform.translation, tr.transform.rotation)
                    self._check_quat(v, topic)
                    if topic == "/tf_static":
                        links[child] = (parent, v, old[2] if old else [])
                    else:
                        entry = old or (parent, None, [])
                        entry[2].append((_ns(tr.header.stamp), v))
                        links[child] = entry
            elif topic == self.pose_source:
                msg = self._deserialize(reader, raw, conn, topic)
                v = self._pose_value(msg, conn.msgtype)
                self._check_quat(v, topic)
                pose_samples.append((_ns(msg.header.stamp), v))
                if not self._pose_frames[0]:
                    child = getattr(msg, "child_frame_id", "")
                    self._pose_frames = (_frame_name(msg.header.frame_id), _frame_name(child))
        if not rgb:
            raise self._error(self.rgb_topic, "no messages")
        if not depth:
            raise self._error(self.depth_topic, "no messages")
        rgb.sort(key=lambda r: r.stamp_ns)
        depth.sort(key=lambda r: r.stamp_ns)
        for lst, topic in ((rgb, self.rgb_topic), (depth, self.depth_topic)):
            for a, b in zip(lst, lst[1:]):
                if a.stamp_ns == b.stamp_ns:
                    raise self._error(topic, f"two images with the same header stamp {a.stamp!r}")
        sizes = {(r.width, r.height) for r in rgb if r.width} | {(d.width, d.height) for d in depth if d.width}
        if len(sizes) > 1:
            (w0, h0), (w1, h1) = sorted(sizes)[:2]
            raise self._error(self.depth_topic, f"images of several sizes ({w0}x{h0} and {w1}x{h1}); colour and "
                                                "depth must be registered to one size (e.g. aligned_depth_to_color)")
        self._rgb, self._depth = rgb, depth
        self._size = next(iter(sizes)) if sizes else None
        self._intrinsics = self._info_intrinsics()

        # 3. poses
        self._chain: list[_Link] = []
        self._pose_track: Optional[PoseTrack] = None
        self.world_frame = world_frame
        self.camera_frame = camera_frame or first_rgb_frame or None
        if self.pose_source == "/tf":
            self._build_chain({c: _Link(p, s, _track(samples) if s is None else None)
                               for c, (p, s, samples) in links.items()}, world_frame)
        elif self.pose_source is not None:
            if not pose_samples:
                raise self._error(self.pose_source, "no messages")
            self._pose_track = _track(pose_samples)
            self.world_frame = world_frame or self._pose_frames[0] or None
        self.topics = {"rgb": self.rgb_topic, "depth": self.depth_topic, "info": self.info_topic,
                       "poses": self.pose_source}

    @staticmethod
    def _pose_value(msg: Any, msgtype: str) -> np.ndarray:
        if msgtype == "geometry_msgs/msg/TransformStamped":
            return _tum(msg.transform.translation, msg.transform.rotation)
        pose = msg.pose.pose if msgtype in ("nav_msgs/msg/Odometry",
                                             "geometry_msgs/msg/PoseWithCovarianceStamped") else msg.pose
        return _tum(pose.position, pose.orientation)

    def _check_quat(self, v: np.ndarray, topic: str) -> None:
        if not np.all(np.isfinite(v)) or not np.linalg.norm(v[3:]) > 1e-9:
            raise self._error(topic, f"pose with a non-finite value or a zero quaternion: {v.tolist()}")

    def _build_chain(self, links: dict[str, _Link], world_frame: Optional[str]) -> None:
        topic = "/tf"
        if not links:
            return
        cam = self.camera_frame
        if not cam:
            raise self._error(self.rgb_topic, "images have no header.frame_id: pass --camera-frame")
        if cam not in links and cam not in {l.parent for l in links.values()}:
            frames = sorted(set(links) | {l.parent for l in links.values()})
            raise self._error(topic, f"camera frame {cam!r} is not in the tf tree (frames: {', '.join(frames)}); "
                                     "pass --camera-frame")
        chain: list[_Link] = []
        frame = cam
        seen = {cam}
        while frame in links and frame != world_frame:
            link = links[frame]
            chain.append(link)
            frame = link.parent
            if frame in seen:
                raise self._error(topic, f"the tf tree has a loop through {frame!r}")
            seen.add(frame)
        if world_frame is not None and frame != world_frame:
            path = " -> ".join([cam] + [l.parent for l in chain])
            raise self._error(topic, f"world frame {world_frame!r} is not above the camera frame in the tf tree "
                                     f"({path}); pass another --world-frame")
        self.world_frame = frame
        self._chain = chain[::-1]  # world first

    def _pose_at(self, t: float) -> Optional[np.ndarray]:
        if self._pose_track is not None:
            v = _pose_at(self._pose_track, t, self.max_dt, self.max_pose_gap)
            return None if v is None else pose_from_tum(v)
        if not self._chain:
            return None
        T: Optional[np.ndarray] = None
        for link in self._chain:
            v = link.static if link.static is not None else _pose_at(link.track, t, self.max_dt, self.max_pose_gap)
            if v is None:
                return None
            M = pose_from_tum(v)
            T = M if T is None else T @ M
        return T

    # ------------------------------------------------------------------ header checks and decoding

    def _check_image(self, msg: Any, msgtype: str, bag_ns: int, topic: str, kind: str) -> ImageRef:
        ns = _ns(msg.header.stamp)
        at = f"image at {_sec(ns)!r}"
        if msgtype == COMPRESSED:
            fmt = msg.format.lower()
            if kind == "depth" and "compresseddepth" not in fmt.replace(" ", ""):
                raise self._error(topic, f"{at}: compressed depth must be 'compressedDepth' PNG, got {msg.format!r}")
            if kind == "depth" and "32fc1" in fmt:
                raise self._error(topic, f"{at}: 32FC1 compressedDepth (quantised inverse depth) is not supported; "
                                         "record 16UC1 or raw depth")
            return ImageRef(_sec(ns), bag_ns, ns, 0, 0, msg.format)
        enc, w, h, step = msg.encoding, int(msg.width), int(msg.height), int(msg.step)
        if kind == "rgb":
            if enc in DEPTH_ENCODINGS:
                raise self._error(topic, f"{at}: encoding {enc!r} is depth, not colour (pass the colour topic with "
                                         "--rgb-topic)")
            if enc not in RGB_ENCODINGS:
                raise self._error(topic, f"{at}: colour encoding {enc!r} is not supported "
                                         f"({', '.join(RGB_ENCODINGS)})")
            bpp = RGB_ENCODINGS[enc][0]
        else:
            if enc not in DEPTH_ENCODINGS:
                raise self._error(topic, f"{at}: depth encoding {enc!r} is not supported (16UC1 or mono16 "
                                         "millimetres, 32FC1 metres)")
            bpp = 2 if DEPTH_ENCODINGS[enc][0] == "u2" else 4
        if w <= 0 or h <= 0:
            raise self._error(topic, f"{at}: empty image {w}x{h}")
        if step < w * bpp:
            other = {2: "16UC1", 4: "32FC1"}.get(step // w) if kind == "depth" and step % w == 0 else None
            hint = f" (the data looks like {other})" if other and other != enc else ""
            raise self._error(topic, f"{at}: encoding {enc!r} needs step >= {w} x {bpp} = {w * bpp} bytes, got step "
                                     f"{step}{hint}")
        if len(msg.data) < h * step:
            raise self._error(topic, f"{at}: {len(msg.data)} data bytes, {enc} {w}x{h} with step {step} needs "
                                     f"{h * step}")
        return ImageRef(_sec(ns), bag_ns, ns, w, h, enc)

    def _check_depth_values(self, depth: np.ndarray, encoding: str, topic: str) -> None:
        valid = depth[depth > 0]
        if valid.size == 0:
            return
        med = float(np.median(valid))
        if DEPTH_ENCODINGS.get(encoding, ("", True))[1] is False and med > 50.0:
            raise self._error(topic, f"32FC1 depth must be metres, but the first image's median is {med:.0f} "
                                     "(millimetres labelled 32FC1?)")
        if DEPTH_ENCODINGS.get(encoding, ("", False))[1] and med * self.depth_scale < 20.0:
            raise self._error(topic, f"16UC1 depth values are {med * self.depth_scale:.0f} at the median: "
                                     f"too small for 1/{self.depth_scale:g} m units (metres stored as integers?)")

    @staticmethod
    def _rows(msg: Any, bpp: int, dtype: str = "u1") -> np.ndarray:
        h, w, step = int(msg.height), int(msg.width), int(msg.step)
        buf = np.frombuffer(memoryview(msg.data), dtype=np.uint8)[: h * step].reshape(h, step)[:, : w * bpp]
        buf = np.ascontiguousarray(buf)
        if dtype == "u1":
            return buf.reshape(h, w, bpp)
        order = ">" if msg.is_bigendian else "<"
        return buf.view(order + dtype).reshape(h, w).astype(dtype, copy=False)

    def _decode_rgb(self, msg: Any, msgtype: str, topic: str) -> np.ndarray:
        import cv2

        if msgtype == COMPRESSED:
            img = cv2.imdecode(np.frombuffer(memoryview(msg.data), dtype=np.uint8), cv2.IMREAD_COLOR)
            if img is None:
                raise self._error(topic, f"image at {_sec(_ns(msg.header.stamp))!r}: cannot decode {msg.format!r}")
            return np.ascontiguousarray(img[..., ::-1])
        bpp, order = RGB_ENCODINGS[msg.encoding]
        px = self._rows(msg, bpp)
        if order is None:
            return np.ascontiguousarray(np.repeat(px, 3, axis=2))
        return np.ascontiguousarray(px[..., list(order)])

    def _decode_depth(self, msg: Any, msgtype: str, topic: str) -> np.ndarray:
        import cv2

        if msgtype == COMPRESSED:
            data = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
            img = cv2.imdecode(data[12:], cv2.IMREAD_UNCHANGED)  # 12-byte compressedDepth header, then PNG
            if img is None or img.dtype != np.uint16 or img.ndim != 2:
                raise self._error(topic, f"image at {_sec(_ns(msg.header.stamp))!r}: cannot decode {msg.format!r} "
                                         "as 16-bit PNG")
            return sanitize_depth(img.astype(np.float32) / np.float32(self.depth_scale))
        dtype, scaled = DEPTH_ENCODINGS[msg.encoding]
        bpp = 2 if dtype == "u2" else 4
        raw = self._rows(msg, bpp, dtype)
        if scaled:
            return sanitize_depth(raw.astype(np.float32) / np.float32(self.depth_scale))
        return sanitize_depth(raw.astype(np.float32, copy=False))

    # ------------------------------------------------------------------ intrinsics

    def _info_intrinsics(self) -> Optional[CameraIntrinsics]:
        if self._camera_info is None:
            return None
        msg, topic = self._camera_info
        k = np.asarray(getattr(msg, "k", None) if hasattr(msg, "k") else msg.K, dtype=np.float64).reshape(-1)
        w, h = int(msg.width), int(msg.height)
        if w <= 0 or h <= 0 or k.size != 9 or not k[0] > 0:
            raise self._error(topic, f"camera is not calibrated (size {w}x{h}, K {k.tolist()})")
        if self._size is not None and (w, h) != self._size:
            raise self._error(topic, f"CameraInfo is for {w}x{h} images but {self.rgb_topic} images are "
                                     f"{self._size[0]}x{self._size[1]}")
        try:
            return CameraIntrinsics(float(k[0]), float(k[4]), float(k[2]), float(k[5]), w, h)
        except InputError as exc:
            raise self._error(topic, str(exc)) from None

    def intrinsics_for(self, width: int, height: int) -> CameraIntrinsics:
        """The camera of a ``width`` x ``height`` frame (explicit file, else CameraInfo, else Kinect default).

        Raises:
            InputError: the camera is for another size.
        """
        if self._intrinsics is None:
            return CameraIntrinsics.kinect_default(width, height)
        if (self._intrinsics.width, self._intrinsics.height) != (width, height):
            src = self.intrinsics_file if self.intrinsics_file is not None else self.path
            raise InputError(f"intrinsics are for {self._intrinsics.width}x{self._intrinsics.height} images but the "
                             f"images are {width}x{height}", src)
        return self._intrinsics

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The camera of this sequence's frames (size of the first colour image)."""
        if self._size is not None:
            return self.intrinsics_for(*self._size)
        return self[0].intrinsics

    # ------------------------------------------------------------------ sequence protocol (IndexedFrames)

    def validate(self) -> None:
        """Nothing left to check: construction already checked every image header of both topics
        (encoding, size, step, data length) and the CameraInfo against the image size."""

    def _message(self, topic: str, ref: ImageRef) -> tuple[Any, str]:
        reader = self._open()
        try:
            conns = reader.topics[topic].connections  # connections belong to the open reader
            for conn, _, raw in reader.messages(connections=conns, start=ref.bag_ns, stop=ref.bag_ns + 1):
                msg = self._deserialize(reader, raw, conn, topic)
                if _ns(msg.header.stamp) == ref.stamp_ns:
                    return msg, conn.msgtype
        except InputError:
            raise
        except Exception as exc:  # the file changed or is damaged where this image lies
            raise self._error(topic, f"cannot read the image at {ref.stamp!r} "
                                     f"({type(exc).__name__}: {str(exc)[:120]})") from None
        raise self._error(topic, f"image at {ref.stamp!r} is no longer in the bag")

    def _load(self, info: BagFrameInfo) -> Frame:
        rmsg, rtype = self._message(self.rgb_topic, info.rgb)
        dmsg, dtype = self._message(self.depth_topic, info.depth)
        rgb = self._decode_rgb(rmsg, rtype, self.rgb_topic)
        depth = self._decode_depth(dmsg, dtype, self.depth_topic)
        if rgb.shape[:2] != depth.shape:
            raise self._error(self.depth_topic, f"depth image at {info.depth.stamp!r} is "
                                                f"{depth.shape[1]}x{depth.shape[0]} but its colour image is "
                                                f"{rgb.shape[1]}x{rgb.shape[0]}")
        try:
            intr = self.intrinsics_for(rgb.shape[1], rgb.shape[0])
        except InputError as exc:
            raise self._error(self.info_topic or self.rgb_topic, str(exc)) from None
        return Frame(rgb=rgb, depth=depth, intrinsics=intr, T_world_cam=info.pose, timestamp=info.timestamp,
                     index=info.index, name=f"{self.rgb_topic}@{info.timestamp:.6f}")

    def __repr__(self) -> str:
        return f"BagSequence({str(self.path)!r}, frames={len(self)}, topics={self.topics})"
