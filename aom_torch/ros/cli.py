"""Command-line flags that open a bag as the sequence of a command (``aom map BAG ...``)."""

from __future__ import annotations

import argparse
from typing import Any, Optional

__all__ = ["add_bag_args", "open_sequence_arg", "SEQ_HELP"]

SEQ_HELP = ("sequence: a TUM folder (see DESIGN.md), or a ROS bag: a ROS 1 .bag, a ROS 2 bag folder "
            "(metadata.yaml; sqlite3 or MCAP), or a .mcap / .db3 file (see docs/ros.md)")


def add_bag_args(p: argparse.ArgumentParser) -> None:
    """The topic and frame flags used when SEQ is a bag (ignored for a TUM folder)."""
    g = p.add_argument_group("ROS bag input (when SEQ is a bag; defaults are found from the message types)")
    g.add_argument("--rgb-topic", metavar="TOPIC",
                   help="colour sensor_msgs/Image or CompressedImage topic (default: the only one with a colour "
                        "encoding)")
    g.add_argument("--depth-topic", metavar="TOPIC",
                   help="depth image topic, registered to the colour image; 16UC1 millimetres or 32FC1 metres "
                        "(default: the only one with a depth encoding)")
    g.add_argument("--camera-info-topic", metavar="TOPIC",
                   help="sensor_msgs/CameraInfo topic (default: the only one, or the one beside the colour topic)")
    g.add_argument("--pose-topic", metavar="TOPIC",
                   help="take camera poses from this nav_msgs/Odometry or geometry_msgs/PoseStamped topic "
                        "instead of /tf + /tf_static")
    g.add_argument("--world-frame", metavar="FRAME",
                   help="tf frame of the map (default: the root of the tf tree above the camera)")
    g.add_argument("--camera-frame", metavar="FRAME",
                   help="tf frame of the camera, the optical frame (z forward) (default: the colour images' "
                        "header.frame_id)")
    g.add_argument("--bag-depth-scale", type=float, default=1000.0, metavar="S",
                   help="16UC1 depth value per metre (default 1000: millimetres, ROS REP 118)")


def open_sequence_arg(args: argparse.Namespace, cfg: Any, intrinsics: Optional[str] = None):
    """A :class:`~aom_torch.io.rosbag.BagSequence` when ``args.seq`` is a bag, else a TUM sequence."""
    from aom_torch.io.rosbag import BagSequence, is_bag_path

    if is_bag_path(args.seq):
        return BagSequence(args.seq, rgb_topic=args.rgb_topic, depth_topic=args.depth_topic,
                           info_topic=args.camera_info_topic, pose_topic=args.pose_topic,
                           world_frame=args.world_frame, camera_frame=args.camera_frame,
                           depth_scale=args.bag_depth_scale, intrinsics_file=intrinsics, max_dt=cfg.general.max_dt)
    from aom_torch.io.tum import TumSequence

    return TumSequence(args.seq, depth_scale=cfg.general.depth_scale, intrinsics_file=intrinsics,
                       max_dt=cfg.general.max_dt, skip_disordered=not getattr(args, "strict", False))

