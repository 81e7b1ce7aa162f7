"""ROS without ROS: bags in and out through the pure-Python ``rosbags`` library.

* :mod:`aom_torch.ros.bag_writer` — a TUM folder (e.g. a simulated sequence) as a ROS 1 bag
  or a ROS 2 bag (sqlite3 or MCAP storage): ``sensor_msgs/Image``, ``CameraInfo``, ``/tf``.
* :mod:`aom_torch.ros.markers` — a map as ``visualization_msgs/MarkerArray`` in a ROS 2 bag, for
  rviz2.
* :mod:`aom_torch.ros.cli` — the ``aom map`` flags that pick a bag's topics and frames.

Reading a bag as a sequence of frames is :class:`aom_torch.io.rosbag.BagSequence`. No ROS
installation is needed for any of it; ``rosbags`` is imported only when a bag is used.
"""

from __future__ import annotations

ROSBAGS_MISSING = "reading or writing ROS bags needs the 'rosbags' package: pip install rosbags"


def require_rosbags() -> None:
    """Raise :class:`~aom_torch.core.errors.InputError` naming the package when rosbags is missing."""
    try:
        import rosbags  # noqa: F401
    except ModuleNotFoundError:
        from aom_torch.core.errors import InputError

        raise InputError(ROSBAGS_MISSING) from None
