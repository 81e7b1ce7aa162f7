"""A map as ``visualization_msgs/MarkerArray`` in a ROS 2 bag, for rviz2.

One ``MarkerArray`` on ``/aom/objects`` (frame ``map`` unless told otherwise) holding, in order:

* a ``DELETEALL`` marker (a replayed bag replaces what an earlier one showed);
* namespace ``boxes``: one ``CUBE`` per object at its box (a stairway's box yawed about z),
  translucent, coloured by class; marker id = object id;
* namespace ``labels``: one ``TEXT_VIEW_FACING`` above each box: ``class #id`` and the top
  attributes with their OAD values (stairway: steps, step height, traversable);
* namespace ``points`` (optional): one ``POINTS`` marker per non-parametric object with (a
  subsample of) its model point cloud, world frame.

Header stamps are 0 ("latest transform" in rviz2), lifetimes 0 (forever). The topic is offered
with ``transient_local`` durability, so ``ros2 bag play`` latches it for rviz2 started later.
Messages are built from the rosbags typestore of the chosen ROS 2 distribution (default
Humble); every field a distribution has but we do not set gets its empty value.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path
from typing import Any, Literal, Sequence

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.mapping.objects import AttributedObjectMap

__all__ = ["CLASS_COLOURS", "DISTROS", "map_marker_array", "write_markers_bag", "MARKER_TOPIC"]

MARKER_TOPIC = "/aom/objects"
DISTROS = ("humble", "iron", "jazzy", "kilted", "foxy", "galactic")
#: RGB in [0, 1] per class (unknown classes grey).
CLASS_COLOURS: dict[str, tuple[float, float, float]] = {
    "bottle": (0.12, 0.47, 0.71), "chair": (1.0, 0.5, 0.05), "sofa": (0.17, 0.63, 0.17),
    "diningtable": (0.84, 0.15, 0.16), "tvmonitor": (0.58, 0.4, 0.74), "stairway": (0.55, 0.34, 0.29),
}
BOX_ALPHA = 0.35
TEXT_HEIGHT = 0.08


def _typestore(distro: str):
    from rosbags.typesys import Stores, get_typestore

    if distro not in DISTROS:
        raise InputError(f"ROS 2 distribution must be one of {', '.join(DISTROS)}, got {distro!r}")
    return get_typestore(Stores[f"ROS2_{distro.upper()}"])


def _empty(ts: Any, name: str) -> Any:
    """A message of type ``name`` with every field at its empty value."""
    from rosbags.typesys.base import Nodetype

    kwargs = {}
    for fname, (ntype, desc) in ts.fielddefs[name][1]:
        kwargs[fname] = _empty_field(ts, ntype, desc, Nodetype)
    return ts.types[name](**kwargs)


def _empty_field(ts: Any, ntype: Any, desc: Any, Nodetype: Any) -> Any:
    if ntype == Nodetype.BASE:
        t = desc[0]
        return "" if t == "string" else False if t == "bool" else 0.0 if t.startswith("float") else 0
    if ntype == Nodetype.NAME:
        return _empty(ts, desc)
    sub, n = desc
    if ntype == Nodetype.ARRAY:
        if sub[0] == Nodetype.BASE and sub[1][0] not in ("string", "bool"):
            return np.zeros(n, dtype=_np_type(sub[1][0]))
        return [_empty_field(ts, sub[0], sub[1], Nodetype) for _ in range(n)]
    if sub[0] == Nodetype.BASE and sub[1][0] not in ("string", "bool"):
        return np.zeros(0, dtype=_np_type(sub[1][0]))
    return []


def _np_type(t: str) -> str:
    return {"byte": "uint8", "char": "uint8", "octet": "uint8"}.get(t, t)


def _label(o: Any, n_attributes: int) -> str:
    head = f"{o.class_name} #{o.id}"
    if o.parametric:
        p = o.model.parameters
        bits = []
        if "num_steps" in p:
            bits.append(f"{int(p['num_steps'])} steps")
        if "step_height" in p:
            bits.append(f"rise {float(p['step_height']):.2f} m")
        if o.model.traversable is not None:
            bits.append("traversable" if o.model.traversable else "not traversable")
        return head + ("\n" + ", ".join(bits) if bits else "")
    if o.model.oad is None:
        return head
    top = sorted(o.model.oad.as_dict().items(), key=lambda kv: (-kv[1], kv[0]))[:n_attributes]
    return head + ("\n" + " ".join(f"{k} {v:.2f}" for k, v in top) if top else "")


def map_marker_array(amap: AttributedObjectMap, frame_id: str = "map", *, points: bool = True,
                     max_points: int = 5000, n_attributes: int = 3, include_tentative: bool = False,
                     distro: str = "humble") -> Any:
    """The ``visualization_msgs/msg/MarkerArray`` of a map (see the module docstring).

    Args:
        amap: the map; its modeled objects (tentative ones too if asked) that have a box.
        frame_id: ``header.frame_id`` of every marker.
        points: add a ``POINTS`` marker per object model.
        max_points: at most this many points per object (every k-th point).
        n_attributes: attributes in a label.
    """
    if not frame_id:
        raise InputError("marker frame id must not be empty (--frame-id)")
    ts = _typestore(distro)
    T = ts.types
    M = T["visualization_msgs/msg/Marker"]

    def marker(ns: str, mid: int, mtype: int, action: int = M.ADD) -> Any:
        m = _empty(ts, "visualization_msgs/msg/Marker")
        m.header.frame_id = frame_id
        m.ns, m.id, m.type, m.action = ns, int(mid), int(mtype), int(action)
        m.pose.orientation.w = 1.0
        return m

    def colour(rgb: Sequence[float], a: float) -> Any:
        return T["std_msgs/msg/ColorRGBA"](r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(a))

    out = [marker("", 0, M.CUBE, M.DELETEALL)]
    cubes, texts, clouds = [], [], []
    for o in amap.objects:
        if not (o.modeled or include_tentative):
            continue
        box = o.current_box()
        if box is None:
            continue
        rgb = CLASS_COLOURS.get(o.class_name, (0.6, 0.6, 0.6))
        c = marker("boxes", o.id, M.CUBE)
        c.pose.position.x, c.pose.position.y, c.pose.position.z = (float(v) for v in box.center)
        c.pose.orientation.z, c.pose.orientation.w = math.sin(box.yaw / 2), math.cos(box.yaw / 2)
        c.scale.x, c.scale.y, c.scale.z = (max(float(v), 1e-3) for v in box.size)
        c.color = colour(rgb, BOX_ALPHA)
        cubes.append(c)
        t = marker("labels", o.id, M.TEXT_VIEW_FACING)
        t.pose.position.x, t.pose.position.y = float(box.center[0]), float(box.center[1])
        t.pose.position.z = float(box.aabb()[1][2]) + 1.5 * TEXT_HEIGHT
        t.scale.z = TEXT_HEIGHT
        t.color = colour((1.0, 1.0, 1.0), 1.0)
        t.text = _label(o, n_attributes)
        texts.append(t)
        if points and not o.parametric and len(o.model.points):
            pts = np.asarray(o.model.points, dtype=np.float64)
            step = max(1, int(math.ceil(len(pts) / max(1, int(max_points)))))
            pts = pts[::step]
            p = marker("points", o.id, M.POINTS)
            p.scale.x = p.scale.y = 0.01
            p.color = colour(rgb, 1.0)
            P = T["geometry_msgs/msg/Point"]
            p.points = [P(x=float(x), y=float(y), z=float(z)) for x, y, z in pts]
            clouds.append(p)
    out += cubes + texts + clouds
    return T["visualization_msgs/msg/MarkerArray"](markers=out)


def _latched_qos() -> list:
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(0, 0)
    return [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, zero, zero,
                QosLiveliness.AUTOMATIC, zero, False)]


def write_markers_bag(amap: AttributedObjectMap, out: PathLike, *, storage: Literal["mcap", "sqlite3"] = "mcap",
                      frame_id: str = "map", topic: str = MARKER_TOPIC, points: bool = True, max_points: int = 5000,
                      include_tentative: bool = False, distro: str = "humble", overwrite: bool = False) -> Path:
    """Write the map's MarkerArray into a new ROS 2 bag folder ``out``; returns ``out``.

    ``out`` ending in ``.mcap`` (``.db3``) is written as that one storage file instead of a bag
    folder (newer ``ros2 bag play`` and Foxglove open it directly; the folder is the portable form).

    The bag is written as ``.<out>.tmp-<pid>`` and renamed when complete. Its one message has
    bag time = the map's last observation (0 when unknown).

    Raises:
        InputError: ``out`` exists (without ``overwrite``), a bad storage, distro or frame id.
    """
    from aom_torch.ros import require_rosbags
    from aom_torch.ros.bag_writer import stamp_to_ns

    require_rosbags()
    from rosbags.rosbag2 import StoragePlugin, Writer

    if storage not in ("mcap", "sqlite3"):
        raise InputError(f"bag storage must be mcap or sqlite3, got {storage!r}")
    if not topic.startswith("/"):
        raise InputError(f"marker topic must start with '/', got {topic!r}")
    out = Path(out)
    single = out.suffix.lower() in (".mcap", ".db3")
    if single:
        want = "mcap" if out.suffix.lower() == ".mcap" else "sqlite3"
        if storage != want:
            raise InputError(f"a {out.suffix} file is {want} storage, but storage {storage!r} was asked for", out)
    if out.exists():
        if not overwrite:
            raise InputError("output exists already (a ROS 2 bag is a new folder; remove it or pass --overwrite)",
                             out)
        shutil.rmtree(out) if out.is_dir() else out.unlink()
    msg = map_marker_array(amap, frame_id, points=points, max_points=max_points, include_tentative=include_tentative,
                           distro=distro)
    ts = _typestore(distro)
    last = [o.last_observation for o in amap.objects if math.isfinite(o.last_observation)]
    stamp = stamp_to_ns(max(last)) if last else 0
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with Writer(tmp, version=9, storage_plugin=plugin) as w:
            conn = w.add_connection(topic, "visualization_msgs/msg/MarkerArray", typestore=ts,
                                    offered_qos_profiles=_latched_qos())
            w.write(conn, max(stamp, 0), ts.serialize_cdr(msg, "visualization_msgs/msg/MarkerArray"))
        out.parent.mkdir(parents=True, exist_ok=True)
        if single:  # a bare .mcap / .db3 file: the storage file alone
            os.replace(tmp / f"{tmp.name}{out.suffix}", out)
            shutil.rmtree(tmp)
        else:
            from aom_torch.ros.bag_writer import rename_bag_folder

            rename_bag_folder(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
