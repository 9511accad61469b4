# PineSORT (Xie et al. 2025; public code imagine-laboratory/pinesort, src/tracker/pinesort.py,
# gmc.py): motion only, ORB camera-motion compensation, confidence-driven stages: high
# detections (score > 0.4) against every track, then the 0.3-0.4 ones against the tracks left
# (IoU > 0.3 both), then whatever is left, high and low, by DIoU (> 0.1). Every detection left
# starts a track unless it sits on one (DIoU > 0.1); a track is shown from its second match and
# removed after 5 frames unmatched.
# Departures (docs/results.md): IoU where PineSORT's first two stages use its EIoU variant plus
# OC-SORT's direction term, and croptrack's ByteTrack Kalman filter (xyah) in place of its
# fading-memory xywh filter.
inherit: croptrack
detections:
  high_thresh: {default: 0.4}
  low_thresh: {default: 0.3}
first:
  association: {default: iou}
  iou_thresh: {default: 0.7}
  unconfirmed_first: {default: true}
appearance:
  metric: {default: none}
low:
  thresh: {default: 0.7}
  on_lost: {default: true}
unconfirmed:
  buffer: {default: 5}
leftover:
  thresh: {default: 0.9}
lifecycle:
  new_track_thresh: {default: 0.3}
  track_buffer: {default: 5}
  birth_overlap: {default: 0.1}
  birth_overlap_metric: {default: diou}
  duplicate_iou: {default: 0.0}
motion:
  camera: {default: orb}
  nsa: {default: "off"}
