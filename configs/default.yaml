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
  # Torch CPU threads of the tensor stages (0 = one per core, less one for the refit worker when mapping.refit_in_background); 1 is faster when other processes share the cores.
  threads: 0
  # Frames between returns of freed heap memory to the system in the mapping loop (glibc malloc_trim; keeps RSS flat over long runs, aom_torch.core.memory; 0 = never).
  release_memory_every: 500

segmentation:
  # MRF variant of Table 2.1 (default HCS: histogram + colour + spatial + smoothness).
  method: hcs
  # Weight of the OSH unary term, eq. 2.3 (§2.3.2).
  alpha: 500.0
  # Weight of the XYZ pairwise distance, eq. 2.5, distances in metres (16 did ~0.01 F1 better on validation seeds).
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
  # OSH model (.npz with its .yaml beside it); empty = the model shipped in aom_torch/models/osh.npz.
  osh_file: ''
  # Upper edge of the d_n (object scale) axis of newly trained OSHs; a model file keeps its own.
  osh_scale_max: 3.0
  # Gaussian blur of the OSH counts at load time, in bins (0 = raw counts as the dissertation; 1 tuned on validation seeds).
  osh_smoothing: 1.0
  # Units of saturation and value in D_color, eq. 2.6 (255 = OpenCV's 8-bit HSV).
  hsv_scale: 255.0
  # Smallest 3D distance in D_XYZ, metres (equal points give beta / floor, not inf).
  xyz_distance_floor: 0.001
  # Smallest HSV distance in D_color, in hsv_scale units (equal colours give gamma / floor).
  colour_distance_floor: 1.0
  # Boxes narrower or lower than this many pixels after clamping get an empty mask.
  min_box_size: 2
  # A class without OSH: use the centred Gaussian prior of GCS (with a warning), or fail.
  missing_osh: gaussian
  # Appearance refinements after the first cut (per-box colour + depth histograms learnt from the cut, then cut again; 0 = chapter 2 as published; 1 tuned on validation seeds).
  refine_iterations: 1
  # Boxes with fewer pixels skip the refinement (their cut is already good and the second cut would cost a third more; 0: every box is refined).
  refine_min_pixels: 12000
  # Weight of the refinement's -ln p(colour, depth | label) unary term (same units as alpha).
  refine_weight: 600.0
  # Levels per RGB channel of the refinement's colour code.
  refine_levels: 8
  # Bins over the box's depth range in the refinement's code (0 = colour only).
  refine_depth_bins: 4
  # Band around the box, as a fraction of its longer side, whose pixels join the refinement's background samples (0 = none).
  refine_ring: 1.0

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
  # Octaves of the HOG pyramid (scales 2^(-i/scales_per_octave)); 1 = scales 1 and 1/sqrt(2).
  hog_octaves: 1
  # Colour and texton features on every pixel (1) or on 2x2-mean pixels (2, faster).
  pixel_stride: 2
  # L1 regularisation weight of the attribute logistic regressions (eq. 4.3).
  l1_strength: 0.0003
  # Attribute model folder (safetensors + YAML); None = the simulator model shipped with aom_torch.
  model: null
  # Torch device of the attribute stage (cpu, cuda, cuda:1, ...).
  device: cpu
  # The six hue attributes (red ... magenta): appendix A's HSV histogram thresholds on the segmentation mask (hsv), or the learned box classifiers (learned); black/gray/light/bright stay learned (shading).
  hue_attributes: hsv
  # Mask head of the attribute model (features pooled over the segmentation mask): auto = used for detections with a mask when the model folder has one; off = box model only (quote 'off' in YAML).
  mask_head: auto
  # Runtime of the attribute stage: torch, or onnxruntime + numpy (no torch; needs the graph of attributes.onnx, same probabilities).
  backend: torch
  # Box-stage ONNX graph of the model for backend onnxruntime (written by `aom export attributes`); None = attributes_box_stage.onnx in the model folder.
  onnx: null
  # Backend torch on the CPU without numba: run the box stage (features, codes, box histograms) as a TorchScript trace of the graph `aom export attributes` exports, traced once per image size (same codes, features to float32 rounding); it holds Python's GIL for none of its ops, so the frame loop's other threads run beside it (false = eager PyTorch). With numba installed (extra 'fast') the eager stage runs compiled kernels, is faster than the trace, and this is not used.
  trace_box_stage: true

reconstruction:
  # Voxel grid size during model fitting, metres (0.5 cm, §5.2).
  voxel_size: 0.005
  # Statistical outlier removal: mode (§2.2.4) or mean (Rusu et al.).
  outlier_method: mode
  # Neighbours K for the mean k-NN distance.
  outlier_k: 30
  # Points farther than this many standard deviations from the mean/mode are removed.
  outlier_std: 1.0
  # Also remove points denser than mean/mode minus outlier_std deviations (Fig. 2.4's ±s).
  outlier_two_sided: false
  # Histogram bins of the mode method; 0 = Freedman-Diaconis rule.
  outlier_bins: 0
  # k-NN of the reconstruction's outlier removal: torch (the tensor grid index, CPU/CUDA), open3d (Open3D's nns, CPU), scipy (SciPy's cKDTree, CPU; releases the GIL), grid (a compiled uniform-grid search, CPU, needs numba: the same distances as scipy's, faster; releases the GIL), auto = grid on CPU when numba is installed, else open3d (scipy for refits in a worker thread, mapping.refit_in_background, and when Open3D is not installed), torch on CUDA; open3d, scipy and grid need no torch (docs/robot.md).
  knn_backend: auto

mapping:
  # k: observations accumulated between refits (§5.1.3); a model is 'modeled' after k.
  modeling_period: 10
  # After its first fit a model refits when its queue holds max(k, refit_growth x the observations already fused into it) observations, at most refit_max_period (0 = every k, as the text; with 0.5 the period grows by half with each refit up to the cap, so a long run's refit cost stops growing; 1 kept less of the iterated outlier removal: demo table precision 0.945 -> 0.743).
  refit_growth: 0.5
  # Largest period of refit_growth, in observations (a mature model still takes new views in this often).
  refit_max_period: 40
  # Stair observations join a model within this distance of its centroid, metres (§3.2.3).
  stair_join_distance: 2.0
  # Observations with fewer 3D points are dropped; for object detections the bound is per 640x480 pixels and scales with the frame's pixel count (12 at 320x240: the same object covers a quarter of the points; aom_torch.mapping.pipeline.scaled_min_points); stairway detections: edge points, as is.
  min_points: 50
  # A model not yet fitted (fewer than k observations) is dropped when not observed for this many seconds (false positives; 0 = never).
  tentative_timeout: 30.0
  # A non-parametric model is confirmed (modeled, exported) only once its box reaches this fraction of its class's smallest instance on every side (aom_torch.core.classes.MIN_CLASS_SIZE: a chair 0.38 x 0.40 m, 0.75 m high; a third of it: 13 cm, 25 cm high); a smaller model is a piece of something (a chair's leg, a strip of wall beside one) and stays tentative: it takes the observations that intersect its box, is refit every k of them, and is dropped like any tentative model when no longer observed (0 = off).
  plausible_size: 0.3333333333333333
  # A non-parametric model (not a bottle) is confirmed only when, in the median of its latest views (view_consistency_max_views), its points cover at least this fraction of the detection box (the rectangle around their projection, inside the box; aom_torch.mapping.objects.box_coverage): a chair's leg seen alone in a hidden chair's box, or a plant in front of a TV in the TV's box, covers a tenth of it, a real object's model most of it. Bottles are exempt (a clear bottle's model holds only the pixels with depth). Until then the model stays tentative as with plausible_size (0 = off).
  view_coverage: 0.2
  # Refit of non-parametric models: Alg. 5.3 (outlier removal + weighted voxel grid) or the voxel grid alone.
  fitter: reconstruction
  # Pool model and queued views in the voxel grid before the outlier removal of a refit (k-NN over the model's voxels, not every view point).
  refit_voxel_first: true
  # A refit keeps a model point only if it projects inside the object's detection box in at least this fraction of the views that see it (0 = off).
  view_consistency: 0.9
  # Points seen by fewer views (and models with fewer views) are not judged.
  view_consistency_min_views: 4
  # Only the latest this many views vote.
  view_consistency_max_views: 60
  # Boxes are grown by this fraction of their size (detector jitter) for the vote.
  view_consistency_margin: 0.05
  # A view does not vote on a model point that lies more than this (metres) + view_consistency_occlusion_z2 d^2 behind its sensor depth d at the point's pixel: the point is hidden there (a chair's leg behind the table falls outside that view's box without being wrong). Each view then keeps its depth, every view_consistency_depth_step-th pixel (38 kB at 640 x 480 and step 4). 0 = off: every view in whose image the point lies votes. With view_part_fraction 0 (the defaults together) Table 2.2's Mode+Views+Masks row went from 94.3/65.3 to 91.2/74.2 on seed 11; the vote costs about 1-2 ms a frame on 2 cores (docs/mapping/view_cleaning.md).
  view_consistency_occlusion: 0.03
  # Quadratic part of that tolerance, 1/metres (times d^2: the sensor's noise).
  view_consistency_occlusion_z2: 0.01
  # The views' depth for the occlusion test keeps every this-th pixel in both directions.
  view_consistency_depth_step: 4
  # A refit keeps a model point only if at least this fraction of the latest views (view_consistency_max_views) that *see* it (it projects into the view's box onto a pixel whose sensor depth is its own, within view_mask_vote_tol + view_mask_vote_tol_z2 z^2) hold that pixel in their cleaned mask (aom_torch.mapping.objects.mask_votes): the multi-view choice of each view's depth segments, against a wall, floor or neighbour that the cleaning gave the object in a minority of views. Each view then keeps its box's depth and mask crop (5 bytes a sample, every view_mask_vote_step-th pixel; the latest views only). 0 = off.
  view_mask_vote: 0.5
  # The views' crops for the mask vote keep every this-th pixel of the box in both directions (2: a quarter of the memory).
  view_mask_vote_step: 2
  # Points seen by fewer views are not judged by the mask vote.
  view_mask_vote_min_views: 2
  # Depth tolerance of 'seen' in the mask vote, metres (plus view_mask_vote_tol_z2 z^2).
  view_mask_vote_tol: 0.02
  # Depth tolerance growing with the squared depth (the sensor's noise), 1/m.
  view_mask_vote_tol_z2: 0.01
  # Run the refits (Alg. 5.3) of `aom map` in a worker thread while the next frame is segmented; their results go into the map, in order, before that frame's observations (deterministic; false = refit in the frame loop).
  refit_in_background: true
  # Frames a background refit may take before the frame loop waits for it: a refit started at frame t goes into the map before frame t + 1 + this many (deterministic; 0 = before the next frame; the model keeps its previous fit meanwhile).
  refit_install_delay: 4
  # Compute the next frame's attribute descriptors, codes and box features in a worker thread while this frame is segmented and mapped (the mask-pooled part waits for the masks; the same probabilities as without; false = all in the frame loop).
  prefetch_attributes: true
  # Segment the next frame's detections in a worker thread while this frame is mapped (the graph cuts hold no GIL where numba is installed; the same masks and map as without: the segmenter is a function of the frame and its detections; false = in the frame loop). With prefetch_attributes too, one pool of two workers takes the next frame's box stage, its cuts (in two parts of about equal box area) and its stair detection, whichever worker is free (dining room, 600 frames, 2 cores, 3 interleaved runs: 96.9 -> 94.0 ms a frame). On 2 cores (interleaved runs, noisy host) the dining room's frame loop took 118-152 against 128-143 ms a frame (medians 126 and 137), the demo's 66-89 against 73-91 (80 and 87); docs/mapping/README.md.
  prefetch_segmentation: true
  # Edge of a coarser grid on which refits judge their model voxels: the k-NN outlier statistics and the multi-view box vote run once per cell and hold for the model voxels inside it (metres; faster, but 0.01 lowered the precision of the demo's table; 0 = judge every model voxel, reconstruction.voxel_size).
  refit_stats_voxel: 0.0
  # Model points closer than this to the floor plane (0 along general.up_axis) are dropped at refits (the floor between legs and under a table is inside every view's box; 0 = off).
  floor_clearance: 0.015
  # Each view's points are voxel-downsampled with weights on arrival (metres; 0 = keep every point).
  view_voxel: 0.005
  # Before lifting, each pixel of the cleaned view takes the mean depth of the view's pixels in its window of this radius (pixels at 640x480, scaled with the width, at least 1) that lie within view_depth_smoothing_rel of its own depth, against the sensor's noise shell (aom_torch.reconstruction.depth_smoothing; 2 = a 5x5 window: views 5-20 points more precise, models 3-12 points more precise and 4-8 points less complete in Table 2.2, docs/mapping/view_cleaning.md; 0 = off, the default).
  view_depth_smoothing: 0.0
  # Neighbours whose depth differs from the pixel's by more than this fraction of it take no part in its mean (edges inside the view stay sharp).
  view_depth_smoothing_rel: 0.03
  # Each view keeps its main 26-connected component on a grid of this edge (drops flying pixels before Alg. 5.1's box test; 0 = off).
  view_component_voxel: 0.04
  # Points a voxel of that grid needs to count as occupied.
  view_component_min_points: 2
  # Each view's mask is first split where neighbouring depths differ by more than view_depth_jump + view_depth_jump_z2 * z^2 (metres; occluders, background and flying pixels become separate segments) and its main segment(s) kept; both 0 = off.
  view_depth_jump: 0.01
  # Quadratic part of that step, 1/metres (Kinect noise and disparity quantisation grow with z^2: a 1/8 px disparity step is 0.0029 z^2).
  view_depth_jump_z2: 0.01
  # Pixels of a view less than this above the floor (general.floor_height along general.up_axis) belong to no object and are dropped before that split (the floor joins a chair's legs to the next chair's); only while floor_clearance > 0 (the floor is known; 0 = off).
  view_floor_clearance: 0.03
  # Band around a view's detection box, as a fraction of its longer side, into which a segment's surface may not run on (see view_box_spill).
  view_box_margin: 0.1
  # A segment whose surface runs on without a depth step into that band over more than this times its own pixels is background or an occluder cut by the box, not the object (0 = off).
  view_box_spill: 0.3
  # Segments besides a view's main (nearest large) one are kept only within this many times the box's metric size (longer side x depth / focal) of its depth.
  view_depth_spread: 1.0
  # Seen through or past the object: a view's main segment that runs on into the box's band over more than this times its own pixels, and lies more than view_depth_spread box sizes behind a segment in front of it that does not run on (the label of a glass bottle and the wall seen through its glass), is background and dropped with the other such segments (0 = off).
  view_through_spill: 1.0
  # A view's main segment (the nearest large one) is taken only among the large segments whose bounding rectangle is at least this fraction of the largest of theirs: the object spans its box, a piece of an undetected occluder in front of it (the far part of a table before a chair) fills a corner (0 = off, the default: 0.5 gave better views on the tuning sequences but 0.2-2.8 points less precise Table 2.2 models; docs/mapping/view_cleaning.md).
  view_main_extent: 0.0
  # Besides a view's main segment, its other depth segments within view_depth_spread are kept when they have at least this fraction of the main one's pixels (an object seen in parts past an occluder); 0, the default = every segment within that depth, however small: a table top seen at a grazing angle keeps only scattered valid pixels, each its own small segment (0.25, the share of rule 2 and the earlier default, dropped them; Table 2.2 recall +5 to +10 points, docs/mapping/view_cleaning.md).
  view_part_fraction: 0.0
  # A segment of a view more than this fraction inside another detection's mask of the frame, where that detection's segment of it is larger, is left to that detection (a half-hidden chair's box holds mostly the chair in front of it; >= 1 = off).
  view_claim: 0.5
  # Depth segments also join neighbours that a depth step parts where the inverse depth runs on linearly through them (a plane seen at a grazing angle: a table top far from the camera steps by several centimetres a row); an occluding edge breaks the linearity (aom_torch.reconstruction.clusters.depth_segments).
  view_depth_slope: false
  # view_claim only where the other detection's own cleaning keeps the segment it holds: a chair's mask that also holds the table top behind it, and drops it, leaves the top to the table instead of taking it from it (off by default: on the Table 2.2 sequences it made the views about as good and the fused models no better; docs/mapping/view_cleaning.md).
  view_claim_kept: false
  # A detection box that touches the image border and whose in-image part is, across that border, narrower than this fraction of its other side is not lifted: the object lies mostly outside the image, and the strip holds a slice of it beside whatever stands next to it (the wall), which nothing in the view tells apart (0 = off).
  view_border_strip: 0.25
  # A frame whose pose moved faster than this (m/s) from the last accepted pose is skipped as a pose jump (0 = no check).
  max_camera_speed: 5.0
  # Same for rotation, degrees per second (0 = no check).
  max_camera_turn_deg: 540.0
  # After this many consecutive jumps the new pose is accepted (the pose source relocalised).
  pose_jump_reset: 5
  # A frame with a smaller fraction of valid depth pixels (all-zero depth, sensor fault) gets no detections mapped.
  min_valid_depth: 0.01
  # A frame whose RGB has a smaller standard deviation (black, saturated or frozen-uniform image) gets no detections mapped.
  min_rgb_std: 2.0

stairs:
  # Nearest usable depth, metres; nearer pixels count as invalid (Kinect: about 0.4 m).
  min_depth: 0.4
  # Farthest usable depth, metres; farther pixels count as invalid.
  max_depth: 5.0
  # Lower Canny threshold on the Sobel gradient of inverse depth 1000/z (units of 1e-3 per metre; a jump from z to z + dz gives about 4000 dz / (z (z + dz)), a plane at distance c about 8000 / (f c)), after the excess step.
  canny_low: 20.0
  # Upper Canny threshold, same units.
  canny_high: 40.0
  # Canny sees the gradient in excess of this many times its local mean (a discontinuity is a thin ridge, an oblique surface a plateau); 0: the plain gradient.
  gradient_excess: 1.5
  # Side of the square of that local mean, pixels.
  excess_window: 9
  # Invalid pixels up to this many pixels from valid depth are filled with the farthest depth around them before Canny (Kinect dropouts along edges, projector shadows).
  fill_holes: 3
  # Edges within this many pixels of invalid depth are boundary edges and removed (Alg. 3.1 l. 3).
  boundary_margin: 2
  # Accumulator votes for probabilistic Hough lines.
  hough_threshold: 30
  # Shortest Hough line, pixels.
  hough_min_length: 30
  # Largest gap inside one Hough line, pixels.
  hough_max_gap: 10
  # Collinear merging: largest direction difference, degrees (Alg. 3.1 l. 5).
  merge_angle_deg: 3.0
  # Collinear merging: largest distance of an end point to the other line, pixels.
  merge_distance: 3.0
  # Collinear merging: largest gap between the two segments along the line, pixels.
  merge_gap: 40.0
  # Occlusion test: a line must separate depths z and z + dz with dz / (z + dz) at least this (median along the line); 0 turns the test off.
  min_jump: 0.04
  # Width of a bin of the slope histogram, degrees (Alg. 3.1 l. 5-6).
  slope_bin_deg: 10.0
  # Fewest vertically overlapping lines for a detection (Alg. 3.1 l. 9).
  min_lines: 3
  # Edge points of each line over its full length, or only in the column window where all lines overlap (the dissertation, which underestimates the width, §3.3.1).
  extent: full
  # Edge pixels up to this many pixels from a line belong to it.
  edge_band: 1
  # An edge pixel takes the nearest valid depth within this many rows (the nosing, not the riser behind it).
  near_radius: 3
  # Project each line's edge points onto the 3D line fitted to them (removes per-pixel depth noise; the dissertation keeps the raw points).
  snap_to_lines: true
  # Detections with a line whose centroid lies farther than this from the edge plane are rejected (metres; nosings are collinear in the cross-section).
  max_plane_residual: 0.04
  # Detections whose edge plane is flatter than this are rejected (no flight is flatter).
  min_pitch_deg: 15.0
  # Detections whose edge plane is steeper are rejected (Alg. 3.1 l. 12); null: robot.max_pitch_deg, as the dissertation. Set it higher to map stairways the robot cannot climb.
  max_pitch_deg: null
  # Voxel grid of the aggregated edge points, metres (1 cm, §3.2.3).
  voxel_size: 0.01
  # Neighbours for statistical outlier removal of edge points.
  outlier_k: 30
  # Standard deviations for statistical outlier removal of edge points.
  outlier_std: 1.0
  # RANSAC plane inlier distance, metres.
  ransac_distance: 0.02
  # RANSAC plane hypotheses.
  ransac_iterations: 400
  # Euclidean clustering of the cross-section: largest distance inside a cluster, metres.
  cluster_tolerance: 0.03
  # Fewest edge points of a step-edge cluster (n in §3.2.3); counted as observed, i.e. voxel weights.
  cluster_support: 250
  # A stairway model is confirmed (modeled, exported) only when it has at least min_lines supported step edges and each pair of adjacent edges rises by the mean step height per step within this fraction of it (even risers; :func:`aom_torch.stairs.model.flight_implausibility`).
  riser_tolerance: 0.25
  # Seed of the RANSAC sampler (fits are repeatable).
  seed: 0

robot:
  # Highest step the robot climbs, metres.
  max_step_height: 0.2
  # Steepest stairway the robot climbs, degrees (also rejects detections, Alg. 3.1 l. 12).
  max_pitch_deg: 40.0
  # Narrowest stairway the robot fits on, metres.
  min_width: 0.55
  # Judge traversability on the estimate plus this many standard deviations (0: the estimate).
  safety_sigma: 0.0
