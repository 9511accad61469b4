# The default configuration, TrackerConfig(): its values are the dataclass defaults (written
# once, in config.py); this file only declares the search space of `croptrack tune`.
track_high_thresh: {type: uniform, range: [0.3, 0.8]}
new_track_thresh: {type: uniform, range: [0.4, 0.9]}
first_association: {type: choice, options: [iou, greedy, hungarian]}
first_iou_thresh: {type: uniform, range: [0.5, 0.95]}
appearance_weight: {type: uniform, range: [0.25, 0.95]}
appearance_gate: {type: uniform, range: [0.1, 1.0]}
delta_second: {type: uniform, range: [50.0, 800.0]}
second_thresh: {type: uniform, range: [0.4, 0.95]}
third_thresh: {type: uniform, range: [0.5, 0.95]}
unconfirmed_thresh: {type: uniform, range: [0.5, 0.95]}
unconfirmed_margin: {type: uniform, range: [0.0, 0.3]}
iou_buffer: {type: uniform, range: [0.0, 0.5]}
track_buffer: {type: randint, range: [10, 90]}
lost_motion: {type: choice, options: [own, static, neighbours]}
camera_motion: {type: choice, options: ["none", detections, auto]}
aspect_noise: {type: uniform, range: [0.01, 0.3]}
loose_thresh: {type: uniform, range: [0.0, 0.95]}
noise_adaptation: {type: uniform, range: [0.0, 0.3]}
noise_scale_min: {type: uniform, range: [0.25, 1.0]}
noise_scale_max: {type: uniform, range: [1.0, 4.0]}
output_box: {type: choice, options: [detection, kalman]}
min_hits: {type: randint, range: [1, 5]}
