"""Multi-view 3D object reconstruction (§2.2.4, Alg. 2.2, Alg. 5.3): k-NN, outlier removal, voxel grids.

Modules (imported on demand, so that the numpy-only voxel grid does not pull in torch):

- :mod:`~aom_torch.reconstruction.knn` — exact k-nearest-neighbour distances with a voxel-cell
  index in tensor form (CPU/CUDA), ``knn_grid``, ``mean_knn_distance``; the ONNX-exportable
  ``CandidateKNN``;
- :mod:`~aom_torch.reconstruction.outliers` — statistical outlier removal, mean method
  (Rusu et al.; Open3D's and PCL's semantics) and mode method (§2.2.4), weighted;
- :mod:`~aom_torch.reconstruction.voxel` — voxel grid keeping per-voxel weights;
- :mod:`~aom_torch.reconstruction.multiview` — ``reconstruct_offline`` (Alg. 2.2) and
  ``reconstruct_online`` (Alg. 5.3).
"""
