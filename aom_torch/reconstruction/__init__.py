"""Multi-view 3D object reconstruction (§2.2.4, Alg. 5.3): voxel grids, outlier removal."""
