format: aom-query-calibration/1
method: platt-logit
fitted_on: ['diningroom:11', 'office:12', 'kitchen:13', 'default:14', 'office:15', 'lounge:16', 'bedroom:17', 'diningroom:18',
  'office:19', 'kitchen:20', 'lounge:21', 'bedroom:22', 'default:23', 'diningroom:24', 'kitchen:25', 'default:26',
  'office:27', 'lounge:28']
frames: 150
size: 320x240
objects: 92
prior_precision: 1.0
note: benchmarks/fit_query_calibration.py; Platt scaling on logit(OAD), MAP with a Gaussian prior on (alpha - 1,
  beta), precision chosen by leave-one-map-out log loss
attributes:
  metal: {alpha: 0.198691, beta: -0.306822, n: 92, positives: 20}
  plastic: {alpha: 0.893309, beta: 0.482359, n: 92, positives: 41}
  cloth: {alpha: 0.428688, beta: -1.132436, n: 92, positives: 13}
  glass: {alpha: 0.7413, beta: -0.152607, n: 92, positives: 10}
  wood: {alpha: 1.755217, beta: -0.170235, n: 92, positives: 25}
  wool: {alpha: 1.052131, beta: -0.00566, n: 92, positives: 0}
  leather: {alpha: 0.322885, beta: -0.303672, n: 92, positives: 12}
  2d_boxy: {alpha: 0.777397, beta: -0.931197, n: 92, positives: 59}
  3d_boxy: {alpha: 0.961875, beta: -0.209533, n: 92, positives: 4}
  round: {alpha: 0.676236, beta: 1.032853, n: 92, positives: 4}
  vertical_cylinder: {alpha: 1.337915, beta: -0.031184, n: 92, positives: 28}
  horizontal_cylinder: {alpha: 0.616493, beta: -0.289576, n: 92, positives: 1}
  clear: {alpha: 0.987271, beta: -1.000163, n: 92, positives: 19}
  shiny: {alpha: 0.646097, beta: 0.312175, n: 92, positives: 67}
  text: {alpha: 0.602007, beta: -0.315691, n: 92, positives: 32}
  furniture_arm: {alpha: 0.737626, beta: -1.186965, n: 92, positives: 16}
  furniture_leg: {alpha: 0.743953, beta: -0.845432, n: 92, positives: 50}
  furniture_back: {alpha: 1.220719, beta: -0.002521, n: 92, positives: 42}
  furniture_seat: {alpha: 1.220719, beta: -0.002521, n: 92, positives: 42}
  screen: {alpha: 1.175053, beta: -0.007199, n: 92, positives: 11}
  red: {alpha: 0.596466, beta: -0.540877, n: 92, positives: 29}
  yellow: {alpha: 0.796098, beta: -1.428738, n: 92, positives: 16}
  green: {alpha: 0.630917, beta: -0.072125, n: 92, positives: 4}
  cyan: {alpha: 0.404517, beta: -2.176911, n: 92, positives: 0}
  blue: {alpha: 0.66842, beta: -0.56639, n: 92, positives: 5}
  magenta: {alpha: 0.617902, beta: -1.212106, n: 92, positives: 2}
  black: {alpha: 0.467476, beta: 0.041732, n: 92, positives: 21}
  gray: {alpha: 0.36208, beta: -0.118847, n: 92, positives: 17}
  light: {alpha: 0.431695, beta: -0.575661, n: 92, positives: 26}
  bright: {alpha: 0.611436, beta: 0.108378, n: 92, positives: 40}
