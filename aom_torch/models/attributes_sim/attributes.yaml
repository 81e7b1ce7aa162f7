format: aom_torch.attributes
version: 1
attributes:
- metal
- plastic
- cloth
- glass
- wood
- wool
- leather
- 2d_boxy
- 3d_boxy
- round
- vertical_cylinder
- horizontal_cylinder
- clear
- shiny
- text
- furniture_arm
- furniture_leg
- furniture_back
- furniture_seat
- screen
- red
- yellow
- green
- cyan
- blue
- magenta
- black
- gray
- light
- bright
trained:
- true
- true
- true
- true
- true
- false
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
- true
feature_size: 9688
codebook_sizes:
  colour: 128
  texton: 256
  hog: 1000
settings:
  pixel_stride: 2
  texton_sigmas:
  - 1.0
  - 2.0
  - 4.0
  texton_iso_sigma: 10.0
  hog_cell: 8
  hog_step: 4
  hog_scales_per_octave: 2
  hog_octaves: 1
  hog_orientations: 9
nonzero_weights: 3180
training:
  source:
    kind: simulator
    scenes:
    - office
    - lounge
    - kitchen
    - bedroom
    - diningroom
    - random
    train_seeds: 100-111
    frames_per_sequence: 40
    codebook_seeds: 100-103
    held_out_scenes:
    - office
    - lounge
    - kitchen
    - bedroom
    - diningroom
    - corridor
    - random
    held_out_seeds: 9000-9001
    boxes: 5584
    objects: 201
    command: python benchmarks/bench_attributes_training.py --work /tmp/aomattr --no-render
      --threads 1 --skip-liblinear --l1 3e-4 --save /tmp/aomattr/model_a3e-4 --plot
      /tmp/aomattr/oad_3e-4.png
  l1_strength: 0.0003
  optimiser: FISTA (proximal gradient) on a KKT-checked working set
  steps: 2910
  fit_seconds: 73.45
metrics:
  held_out_auc:
    metal: 0.6855
    plastic: 0.72
    cloth: 0.6327
    glass: 0.8643
    wood: 0.8591
    wool: null
    leather: 0.7134
    2d_boxy: 0.6802
    3d_boxy: 0.8775
    round: 0.6964
    vertical_cylinder: 0.9012
    horizontal_cylinder: null
    clear: 0.9145
    shiny: 0.659
    text: 0.9487
    furniture_arm: 0.8222
    furniture_leg: 0.9694
    furniture_back: 0.8803
    furniture_seat: 0.8803
    screen: 0.8947
    red: 0.9544
    yellow: 0.8184
    green: 0.98
    cyan: null
    blue: 0.9927
    magenta: 1.0
    black: 0.8166
    gray: 0.8878
    light: 0.6129
    bright: 0.8078
  held_out_mean_auc: 0.8322
  nonzero_fraction: 0.01132
mask_head:
  format: aom_torch.attributes.mask_head
  version: 1
  attributes:
  - metal
  - plastic
  - cloth
  - glass
  - wood
  - wool
  - leather
  - 2d_boxy
  - 3d_boxy
  - round
  - vertical_cylinder
  - horizontal_cylinder
  - clear
  - shiny
  - text
  - furniture_arm
  - furniture_leg
  - furniture_back
  - furniture_seat
  - screen
  - red
  - yellow
  - green
  - cyan
  - blue
  - magenta
  - black
  - gray
  - light
  - bright
  use:
  - metal
  - plastic
  - cloth
  - wood
  - 2d_boxy
  - round
  - vertical_cylinder
  - clear
  - furniture_arm
  - furniture_leg
  - furniture_back
  - furniture_seat
  - screen
  - black
  - gray
  - bright
  box_feature_size: 9688
  mask_feature_size: 1439
  appearance_size: 40
  shape_size: 15
  classes:
  - bottle
  - chair
  - sofa
  - diningtable
  - tvmonitor
  - stairway
  nonzero_weights: 624
  training:
    l1_strength:
      metal: 0.0003
      plastic: 0.0003
      cloth: 0.0003
      wood: 0.0003
      2d_boxy: 0.0001
      round: 0.0001
      vertical_cylinder: 0.0001
      clear: 0.0001
      furniture_arm: 0.0003
      furniture_leg: 0.0003
      furniture_back: 0.0003
      furniture_seat: 0.0003
      screen: 0.0003
      black: 0.0003
      gray: 0.0001
      bright: 0.0003
    features:
      metal: class
      plastic: class
      cloth: class
      wood: mask
      2d_boxy: class
      round: class
      vertical_cylinder: class
      clear: class
      furniture_arm: class
      furniture_leg: class
      furniture_back: class
      furniture_seat: class
      screen: class
      black: class
      gray: class
      bright: class
    command: python benchmarks/bench_attributes_training.py --masks --no-render --train-seeds
      100-111 --sweep 3e-4 1e-4 --classes --keep-box-model --max-steps 3000 --train-masks
      true hcs --fit-masks true --val-masks hcs --also-held-out-masks hcs --base-model
      /tmp/aom_attr_h4/old_shipped --save /tmp/aom_attr_h5/ship_truefit --threads
      1
  metrics:
    held_out_auc_scorer:
      metal: 0.7495
      plastic: 0.7313
      cloth: 0.8126
      glass: 0.8643
      wood: 0.9964
      wool: null
      leather: 0.7134
      2d_boxy: 0.9812
      3d_boxy: 0.8776
      round: 0.9966
      vertical_cylinder: 1.0
      horizontal_cylinder: null
      clear: 0.9646
      shiny: 0.659
      text: 0.9487
      furniture_arm: 0.8063
      furniture_leg: 1.0
      furniture_back: 1.0
      furniture_seat: 1.0
      screen: 1.0
      red: 1.0
      yellow: 0.9996
      green: 1.0
      cyan: null
      blue: 1.0
      magenta: 1.0
      black: 0.9801
      gray: 0.8821
      light: 0.6127
      bright: 0.8439
    held_out_mean_auc_scorer: 0.9044
    held_out_mean_auc_scorer_hcs_masks: 0.8969
