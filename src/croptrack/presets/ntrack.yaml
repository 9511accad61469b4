# NTrack (Muzaddid and Beksi, IEEE T-ASE 2024; public code
# robotic-vision-lab/NTrack-A-Multiple-Object-Tracker, src/byte_tracker.py, ntrack.py):
# ByteTrack (score-fused IoU, thresholds 0.6 / 0.7 birth / 0.9, 0.5, 0.7; 60-frame buffer) whose
# tracks move by the dense optical flow at them, lost tracks by their neighbours' motion, and
# filtered (not detection) boxes out.
# Simplified (docs/results.md): a track's flow is the median over its inner box on a frame
# downscaled 4x (NTrack: a 2x2 patch at full resolution); the per-track particle filter becomes
# the Kalman filter (its estimate is a weighted mean of a unimodal cloud), and the neighbours'
# per-axis line fits become their median velocity.
inherit: bytetrack
first:
  iou_thresh: {default: 0.9}
lifecycle:
  new_track_thresh: {default: 0.7}
  track_buffer: {default: 60}
motion:
  camera: {default: "none"}
  output_box: {default: kalman}
  model: {default: flow}
  lost_motion: {default: neighbours}
