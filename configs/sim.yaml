# Simulation (SIMULATION ONLY): simulated eye, simulated operator population, screen and
# simulated arm controller, trial detectors. These restate the embedded defaults of
# app/sim/config.py (SimConfig, the `sim` section of the system config); edit a copy of
# configs/ and pass --config DIR, or override a key with --set sim.eye.rate_hz=120.
#
# Units are in the key names. Pairs under `operator` are (mean, sd) of the seeded
# population each simulated participant is drawn from (participant: null = drawn from
# the trial seed). Depth errors are along the camera's optical axis.
# Where the camera image is drawn on the simulated screen is configs/gaze.yaml's
# video_pane (one placement for the simulated eye and the gaze pipeline).
physics_timestep_s: 0.002
seed: 0                       # scene layout of the first trial (demo, serve; demo --seed)
participant: null
eye:
  rate_hz: 60.0
  noise_deg: 0.2
  drift_deg_per_sqrt_s: 0.1
  microsaccade_rate_hz: 1.2
  microsaccade_amplitude_deg: 0.3
  saccade_speed_deg_per_s: 350.0
  fixation_duration_s: [0.25, 0.6]
  blink_interval_s: 4.0
  blink_duration_s: 0.15
  loss_rate_per_min: 0.5
  loss_duration_s: [0.3, 1.2]
  scan_duration_s: 2.0
  look_ahead_s: 3.0
  glance_interval_s: 2.5
  glance_duration_s: 0.3
screen:
  width_px: 1920
  height_px: 1080
  width_cm: 53.1
  height_cm: 29.9
  distance_cm: 60.0
operator:
  depth_error_sd_m: [0.025, 0.008]
  depth_bias_m: [0.0, 0.01]
  lateral_error_sd_m: [0.006, 0.002]
  hand_stiffness_n_per_m: [60.0, 15.0]
  hand_mass_kg: [0.25, 0.05]
  hand_damping_ratio: [0.8, 0.1]
  reach_speed_m_s: [0.06, 0.015]
  arrive_tolerance_m: [0.008, 0.002]
  dwell_s: [0.4, 0.1]
  correction_gain_per_s: [1.5, 0.4]
  retry_error_shrink: [0.6, 0.1]
  clearance_m: 0.06
arm:
  ik_period_s: 0.01
  max_tool_speed_m_s: 0.4
  ik_damping_m: 0.02
  servo_natural_freq_rad_s: 50.0   # arm joint servos: tracking error = tool beyond command
  servo_damping_ratio: 1.0
detectors:
  timeout_s: 60.0
  obstacle_tolerance_m: 0.015
  obstacle_tilt_tolerance_deg: 10.0
  lift_success_m: 0.05
  ball_off_stand_m: 0.03
  cut_max_offset_m: 0.012
  strip_push_tolerance_m: 0.02   # strip shoved along its normal farther: pushed off its place
  strip_press_tolerance_m: 0.005 # strip pressed down on its edge farther (a blade on it): bent
  scissors_closed_rad: 0.08
trial_gaze_filters:           # while the gaze is simulated, for filters gaze.target leaves null
  ee_exclusion_radius_px: 25.0
  object_min_height_m: 0.02
person:                       # a person at a browser as the operator (SetOperator person)
  gaze_timeout_s: 0.5         # no mouse position for longer -> lost gaze samples
  stylus_half_extent_m: [0.08, 0.06, 0.035]  # virtual stylus box (device frame, m)
  stylus_velocity_tau_s: 0.03 # low-pass of the stylus velocity
