# Gaze pipeline (app/gaze, SPEC sections 2 and 4; the `gaze` section of the system
# config). Restates the embedded defaults. The 0.75 s tracking-loss rule of SPEC 3 is the
# intent tracker's: controller.yaml intent.tracking_loss_s.
# Thresholds in deg (deg/s) apply when `screen` is set; those in px (px/s) when it is null.
fixation:                  # app.gaze.fixation; one set for every tracker and rate
  speed_span_s: 0.008      # speed over >= this long (s; the previous sample below 125 Hz)
  onset_span_s: 0.005      # ... and over >= this long, for saccade onsets (s; 0: off)
  long_span_s: 0.028       # ... and over >= this long, for saccades hidden in a noisy
                           # tracker's noise at <= 125 Hz (s; 0: off)
  saccade_speed_k: 3.5     # a saccade: speed > saccade_speed_k x speed noise ...
  saccade_speed_floor_deg_s: 20.0   # ... and > this (deg/s; px/s without a screen)
  saccade_speed_floor_px_s: 750.0
  settle_speed_k: 6.0      # at rest: speed <= settle_speed_k x speed noise ...
  settle_threshold_ratio: 0.8   # ... and <= this x the saccade threshold (hysteresis) ...
  settle_calm_s: 0.001     # ... for this long (s) after a saccade: then a fixation ...
  settle_time_s: 0.02      # ... or anyway this long (s) after the saccade
  onset_k: -0.5            # decision delay: the sample before a saccade is its onset unless
                           # that far (x scatter) behind the fixation centroid ...
  onset_k_at_floor: 0.5    # ... or, when the speed floor (not the noise) set the saccade
                           # threshold, only if that far (x scatter) ahead of it ...
  onset_k_caught_late: 0.0 # ... or this far where the saccade sample's shorter speed span
                           # reaches back past the sample before it (>= 200 Hz: caught late)
  onset_move_k: 2.0        # ... and, if its speed spans one sample interval, only if it
                           # moved faster than this (x speed noise) from its predecessor
  noise_init_speed_deg_s: 10.0   # noise estimates before the first samples (deg/s, px/s)
  noise_init_speed_px_s: 380.0
  noise_init_scatter_deg: 0.1    # (deg, px)
  noise_init_scatter_px: 4.0
  noise_window: 512        # values in each running-median noise estimate
  noise_update_every: 32   # recompute the medians every this many samples
  scatter_baseline: 8      # scatter = distance to the mean of this many previous samples
  max_gap_s: 0.1           # longer data loss (blink) ends the fixation (s)
  decision_delay_samples: 1   # final label waits 1 valid sample (saccade onsets); 0: off
  event_confirm_within_s: 0.004   # a lone fast sample this close to both neighbours is no
                                  # saccade (needs the delay); 0: off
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
