"""Pictures of a map: occupancy grid (and ROS map_server files), top-down map with objects
(Fig. 5.6), OAD bar plots (Fig. 4.2), attribute convergence (Fig. 5.9), stairway views
(Fig. 3.3), and the self-contained HTML report of ``aom report``.

matplotlib is imported only by :mod:`aom_torch.viz.plots` (the ``viz`` extra).
"""

from aom_torch.viz.occupancy import OccupancyConfig, OccupancyGrid, occupancy_from_frames, write_map_server

__all__ = ["OccupancyConfig", "OccupancyGrid", "occupancy_from_frames", "write_map_server"]
