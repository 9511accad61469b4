# The default configuration, TrackerConfig(): its values are the dataclass defaults (written
# once, in config.py); this file only declares the search space of `croptrack tune`.
detections:
  high_thresh: {type: uniform, range: [0.3, 0.8]}
  iou_buffer: {type: uniform, range: [0.0, 0.5]}
first:
  association: {type: choice, options: [iou, greedy, hungarian]}
  iou_thresh: {type: uniform, range: [0.5, 0.95]}
  unconfirmed_margin: {type: uniform, range: [0.0, 0.3]}
  lost_margin: {type: uniform, range: [0.0, 0.3]}
  lost_margin_frames: {type: randint, range: [0, 90]}
appearance:
  weight: {type: uniform, range: [0.25, 0.95]}
  gate: {type: uniform, range: [0.1, 1.0]}
second:
  delta: {type: uniform, range: [50.0, 800.0]}
  thresh: {type: uniform, range: [0.4, 0.95]}
low:
  thresh: {type: uniform, range: [0.5, 0.95]}
loose:
  thresh: {type: uniform, range: [0.0, 0.95]}
  lost_margin: {type: uniform, range: [0.0, 0.3]}
  lost_margin_frames: {type: randint, range: [0, 90]}
motion_reid:
  gate: {type: uniform, range: [0.3, 2.0]}
  growth: {type: uniform, range: [0.0, 0.1]}
  min_speed: {type: uniform, range: [0.0, 0.3]}
  image_speed: {type: uniform, range: [0.1, 0.5]}
  carried_min_lost: {type: randint, range: [1, 10]}
lifecycle:
  new_track_thresh: {type: uniform, range: [0.4, 0.9]}
  track_buffer: {type: randint, range: [10, 90]}
  min_hits: {type: randint, range: [1, 5]}
  revival_hits: {type: randint, range: [0, 3]}
gaps:
  max_frames: {type: randint, range: [1, 6]}
  min_miss_rate: {type: uniform, range: [0.02, 0.2]}
smoothing:
  lag: {type: randint, range: [1, 6]}
crossings:
  threshold: {type: uniform, range: [0.2, 0.8]}
  overlap: {type: uniform, range: [0.1, 0.6]}
  before: {type: randint, range: [6, 30]}
  live_before: {type: randint, range: [4, 30]}
refinds:
  size: {type: uniform, range: [0.3, 1.0]}
  scale: {type: uniform, range: [0.0, 0.4]}
  after: {type: randint, range: [10, 90]}
motion:
  camera: {type: choice, options: ["none", detections, auto]}
  output_box: {type: choice, options: [detection, kalman]}
  lost_motion: {type: choice, options: [own, static, neighbours]}
  birth_motion: {type: choice, options: [zero, neighbours]}
  aspect_noise: {type: uniform, range: [0.01, 0.3]}
  noise_adaptation: {type: uniform, range: [0.0, 0.3]}
  noise_scale_min: {type: uniform, range: [0.25, 1.0]}
  noise_scale_max: {type: uniform, range: [1.0, 4.0]}
  output_noise_min: {type: uniform, range: [0.1, 1.0]}
