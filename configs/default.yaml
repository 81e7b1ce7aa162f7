# aom_torch default configuration: every tunable, with its default.
# A config file passed with --config may hold any subset of these keys.

general:
  # Object classes the map knows (PASCAL VOC names); stairway is the parametric one.
  classes: [bottle, chair, sofa, diningtable, tvmonitor, stairway]
  # Attribute names and their order (Table 1.1 plus the colour attributes of appendix A).
  attributes: [metal, plastic, cloth, glass, wood, wool, leather, 2d_boxy, 3d_boxy, round, vertical_cylinder, horizontal_cylinder, clear, shiny, text, furniture_arm, furniture_leg, furniture_back, furniture_seat, screen, red, yellow, green, cyan, blue, magenta, black, gray, light, bright]
  # World axis that points up (against gravity).
  up_axis: z
  # Height of the floor along the up axis, metres.
  floor_height: 0.0
  # Raw depth value per metre in 16-bit depth images (TUM: 5000).
  depth_scale: 5000.0
  # Largest time difference, seconds, for associating rgb, depth, poses and detections.
  max_dt: 0.02

segmentation:
  # MRF variant of Table 2.1 (default HCS: histogram + colour + spatial + smoothness).
  method: hcs
  # Weight of the OSH unary term, eq. 2.3 (§2.3.2).
  alpha: 500.0
  # Weight of the XYZ pairwise distance, eq. 2.5.
  beta: 0.5
  # Weight of the HSV colour pairwise distance, eq. 2.6.
  gamma: 2000.0
  # Constant smoothness penalty, eq. 2.4.
  kappa: 250.0
  # Bins per axis of the Object Scale Histograms (u_n, v_n, d_n), eq. 2.1.
  osh_bins: 100
  # Floor for empty histogram bins instead of -inf in -ln OSH.
  empty_bin_probability: 1.0e-06
  # Weight of the convexity/normal potential (Lai et al.) in HCSN.
  hcsn_lambda: 1.0
  # Epsilon of the convexity/normal potential in HCSN.
  hcsn_epsilon: 0.1

attributes:
  # k-means centres of the LAB colour codebook (Alg. 4.1).
  colour_centres: 128
  # k-means centres of the texton codebook.
  texton_centres: 256
  # k-means centres of the HOG codebook.
  hog_centres: 1000
  # HOG cell size in pixels (Dalal-Triggs).
  hog_cell: 8
  # HOG block step in pixels.
  hog_step: 4
  # HOG scales per octave.
  hog_scales_per_octave: 2
  # L1 regularisation weight of the attribute logistic regressions (eq. 4.3).
  l1_strength: 0.001

reconstruction:
  # Voxel grid size during model fitting, metres (0.5 cm, §5.2).
  voxel_size: 0.005
  # Statistical outlier removal: mode (§2.2.4) or mean (Rusu et al.).
  outlier_method: mode
  # Neighbours K for the mean k-NN distance.
  outlier_k: 30
  # Points farther than this many standard deviations from the mean/mode are removed.
  outlier_std: 1.0

mapping:
  # k: observations accumulated between refits (§5.1.3); a model is 'modeled' after k.
  modeling_period: 10
  # Stair observations join a model within this distance of its centroid, metres (§3.2.3).
  stair_join_distance: 2.0
  # Observations with fewer 3D points are dropped.
  min_points: 50

stairs:
  # Lower Canny threshold on the 8-bit scaled depth image.
  canny_low: 50.0
  # Upper Canny threshold.
  canny_high: 150.0
  # Accumulator votes for probabilistic Hough lines.
  hough_threshold: 40
  # Shortest Hough line, pixels.
  hough_min_length: 40
  # Largest gap inside one Hough line, pixels.
  hough_max_gap: 10
  # Fewest vertically overlapping lines for a detection (Alg. 3.1).
  min_lines: 3
  # Voxel grid of the aggregated edge points, metres (1 cm).
  voxel_size: 0.01
  # Fewest points of a step-edge cluster (§3.2.2).
  cluster_support: 250
  # Neighbours for statistical outlier removal of edge points.
  outlier_k: 30
  # Standard deviations for statistical outlier removal of edge points.
  outlier_std: 1.0
  # RANSAC plane inlier distance, metres.
  ransac_distance: 0.02

robot:
  # Highest step the robot climbs, metres.
  max_step_height: 0.2
  # Steepest stairway the robot climbs, degrees (also rejects detections, Alg. 3.1 l. 12).
  max_pitch_deg: 40.0
  # Narrowest stairway the robot fits on, metres.
  min_width: 0.55
