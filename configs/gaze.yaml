# Gaze pipeline (app/gaze, SPEC sections 2 and 4; the `gaze` section of the system
# config). Restates the embedded defaults. The 0.75 s tracking-loss rule of SPEC 3 is the
# intent tracker's: controller.yaml intent.tracking_loss_s.
# Thresholds in deg apply when `screen` is set; those in px when it is null.
fixation:
  step_k: 3.0              # step > step_k * step noise breaks the window (a saccade)
  dispersion_k: 3.5        # distance to window centroid > dispersion_k * scatter breaks it
  settle_k: 2.0            # a window is settled after a step <= settle_k * step noise ...
  settle_time_s: 0.01      # ... or after this long (s); only settled windows are fixations
  step_floor_deg: 0.04     # smallest step threshold (deg / px)
  step_floor_px: 1.5
  dispersion_floor_deg: 0.1   # smallest dispersion threshold (deg / px)
  dispersion_floor_px: 4.0
  noise_init_deg: 0.1      # noise estimate before the first step (deg / px)
  noise_init_px: 4.0
  noise_window: 64         # values in each running-median noise estimate
  noise_update_every: 16   # recompute the median every this many steps
  scatter_baseline: 8      # scatter = distance to the mean of this many previous samples
  min_samples: 2           # a window of at least this many samples is a fixation
  min_duration_s: 0.0      # ... lasting at least this long (s)
  max_gap_s: 0.1           # longer data loss (blink) ends the fixation (s)
  decision_delay_samples: 1   # final label waits 1 valid sample (saccade onsets); 0: off
  onset_k: -0.5            # ... onset unless that far (x scatter) behind the centroid
screen: null               # e.g. {width_px: 1920, height_px: 1080, width_cm: 53.0, height_cm: 30.0, distance_cm: 60.0}
video_pane:                # where the camera image is drawn on the operator's screen
  x_px: 320.0
  y_px: 60.0
  width_px: 1280.0
  height_px: 960.0
  image_width_px: 640
  image_height_px: 480
target:
  neighbourhood_radius_px: 2     # robust depth: median of valid pixels within this radius
  ee_exclusion_radius_px: null   # drop fixations this close to the end effector's pixel
  support_z_m: null              # require an object: world z >= support_z_m + min_height_m
  min_height_m: null
# Target acquisition (app.gaze.pipeline, the runtime's one gaze path): the gaze must
# stay on a place (points within retarget_distance_m, gaps <= dwell_max_gap_s) for
# dwell_s before it sets or moves the target (longer than glances at obstacles or the
# hand, and scanning fixations); while it stays there the target follows its running
# mean; another place moves it only when farther than retarget_distance_m from it.
dwell_s: 0.8               # s
retarget_distance_m: 0.03  # world m
dwell_max_gap_s: 0.3       # s (blinks, saccades the fixation filter sees in noise)
history_window_s: null     # e.g. 2.0: target = candidate with most fixation time in this window (s)
history_merge_radius_m: 0.03   # targets closer than this are one candidate (m)
