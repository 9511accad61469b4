# FastTracker (Hashempoor and Hwang 2025, arXiv 2508.14370; values from its public MOT17
# configuration): ByteTrack (IoU, no score fusion, 0.85) with occlusion-aware restoration. An
# unmatched track whose box a matched track covers by > 70 % is occluded: its velocity rolls back
# 5 updates and is damped (x 0.89), its box grows (x 1.1), and it stays tracked up to 10 frames,
# then lost, but not removed within 40 frames of the occlusion. Every unmatched track stays
# tracked 2 frames, an unconfirmed one waits as lost, and no track is born on an alive one
# (IoU > 0.7). No appearance, no camera-motion compensation.
# Departures (docs/results.md): the position roll-back (3 updates) is left out: under camera
# motion an earlier position is in an earlier frame's pixels. Frame counts are at 30 fps, scaled.
inherit: bytetrack
detections:
  high_thresh: {default: 0.7}
first:
  iou_thresh: {default: 0.85}
  fuse_score: {default: false}
unconfirmed:
  buffer: {default: 30}
lifecycle:
  new_track_thresh: {default: 0.7}
  miss_grace: {default: 2}
  birth_overlap: {default: 0.7}
occlusion:
  cover: {default: 0.7}
  frames: {default: 10}
  window: {default: 40}
  rollback: {default: 5}
  damping: {default: 0.89}
  enlarge: {default: 1.1}
motion:
  output_box: {default: kalman}
