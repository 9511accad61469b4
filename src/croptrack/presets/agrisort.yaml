# AgriSORT (Saraceni et al., ICRA 2024; public code Lio320/AgriSORT, agriSORT.py, tracker/):
# motion only. One IoU association (IoU > 0.3, Hungarian) of every track with every detection
# the detector kept (score >= 0.3), a constant-position Kalman filter that only the camera's
# motion moves (sparse optical flow, full affine, RANSAC 5 px), a track confirmed on its 4th
# match and kept 10 frames unmatched, Kalman boxes out.
# Departures (docs/results.md): detection boxes are masked out of the flow (AgriSORT does not
# mask them), the lost buffer is 10 frames at 30 fps scaled to the frame rate (fixed 10 frames
# in the code), and the code's integer rounding of the state is not copied.
inherit: croptrack
detections:
  high_thresh: {default: 0.3}
  low_thresh: {default: 0.3}
first:
  association: {default: iou}
  iou_thresh: {default: 0.7}
  unconfirmed_first: {default: true}
appearance:
  metric: {default: none}
unconfirmed:
  buffer: {default: 10}
lifecycle:
  new_track_thresh: {default: 0.3}
  min_hits: {default: 4}
  track_buffer: {default: 10}
  duplicate_iou: {default: 0.0}
motion:
  camera: {default: agrisort-flow}
  output_box: {default: kalman}
  nsa: {default: "off"}
  model: {default: position}
