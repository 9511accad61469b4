# CropTrack as in the paper (Algorithm 1): one-to-many greedy first association on the
# re-ranked appearance distance, fused second association, ByteTrack's low-score third
# association, EMA prototype bank (P = 3) and the NSA Kalman filter.
# Every default is written once, in TrackerConfig (config.py): a `default` here is where the
# paper differs from it (the default configuration's departures, docs/results.md); `type` with
# `range` or `options` is the search space of `croptrack tune`.
detections:
  high_thresh: {default: 0.6, type: uniform, range: [0.3, 0.8]}
  low_thresh: {type: uniform, range: [0.05, 0.3]}
  iou_buffer: {type: uniform, range: [0.0, 0.5]}
# Search space of keys where the paper and the default agree (here and in the sections).
first:
  association: {default: greedy}
  iou_thresh: {type: uniform, range: [0.5, 0.95]}
  unconfirmed_first: {default: false, type: choice, options: [false, true]}
  unconfirmed_margin: {default: 0.0}
  lost_margin: {default: 0.0}
appearance:
  metric: {default: reranking}
  weight: {type: uniform, range: [0.25, 0.95]}
  gate: {type: uniform, range: [0.1, 1.0]}
  k1: {type: randint, range: [5, 30]}
  k2: {type: randint, range: [1, 10]}
  lambda_r: {type: uniform, range: [0.0, 0.8]}
second:
  delta: {type: uniform, range: [50.0, 800.0]}
  thresh: {type: uniform, range: [0.4, 0.95]}
  gate: {type: choice, options: ["none", mahalanobis]}
low:
  thresh: {default: 0.5, type: uniform, range: [0.3, 0.8]}
  on_lost: {type: choice, options: [false, true]}
unconfirmed:
  thresh: {default: 0.7, type: uniform, range: [0.5, 0.9]}
  buffer: {default: 0}
loose: null  # the paper has no loose pass
motion_reid: null  # the paper re-identifies by appearance alone
gaps: null  # the paper writes a track's matched frames only
smoothing: null  # and each box as the filter had it then
crossings: null  # and the ids as the frame-by-frame association left them
refinds: null
lifecycle:
  track_buffer: {default: 30, type: randint, range: [10, 90]}
  min_hits: {default: 2}
  revival_hits: {default: 0}
  backfill: {default: false}
  new_track_thresh: {default: 0.6, type: uniform, range: [0.3, 0.9]}
motion:
  camera: {default: "none", type: choice, options: ["none", detections]}
  output_box: {default: detection, type: choice, options: [detection, kalman]}
  nsa: {type: choice, options: ["off", paper]}
  lost_motion: {type: choice, options: [own, static, neighbours]}
  birth_motion: {default: zero, type: choice, options: [zero, neighbours]}
  aspect_noise: {default: 0.01}
  noise_adaptation: {default: 0.0}
