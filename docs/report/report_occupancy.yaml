image: report_occupancy.pgm
resolution: 0.050000
origin: [-0.200000, -0.050000, 0.000000]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
