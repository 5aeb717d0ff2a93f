# Controller config (app/config/controller.py): the paper's defaults, restated.
# SI units everywhere; the paper's tables list (theta deg, H cm, S cm).
# Frames: device = stylus (OpenHaptics: x right, y up, z toward the operator, m);
# world = robot base (m, z up, x forward along the camera's view, table at z = 0).

# The paper's 8 boundary parameter sets, (theta, H, S) = (wall_angle_deg, height_m, bottom_radius_m).
parameter_sets:
  1: {wall_angle_deg: 30.0, height_m: 0.05, bottom_radius_m: 0.03}
  2: {wall_angle_deg: 30.0, height_m: 0.05, bottom_radius_m: 0.05}
  3: {wall_angle_deg: 30.0, height_m: 0.10, bottom_radius_m: 0.03}
  4: {wall_angle_deg: 30.0, height_m: 0.10, bottom_radius_m: 0.05}
  5: {wall_angle_deg: 60.0, height_m: 0.05, bottom_radius_m: 0.03}
  6: {wall_angle_deg: 60.0, height_m: 0.05, bottom_radius_m: 0.05}
  7: {wall_angle_deg: 60.0, height_m: 0.10, bottom_radius_m: 0.03}
  8: {wall_angle_deg: 60.0, height_m: 0.10, bottom_radius_m: 0.05}

# Task presets: the paper chose set 2 for cutting, set 5 for grasping. The assist target is
# the gazed surface point moved target_offset_m deeper (grasping: about the tennis ball's
# radius, so the fingers close around its centre), along target_offset_direction:
# approach_axis (SPEC 4's wording) or view_ray (from the camera through the gazed point;
# beyond SPEC 4's letter: an oblique camera sees the ball's near side, whose centre lies
# one radius further along the ray, not below along world up; needs the camera position,
# falls back to approach_axis without it). Cutting has no offset, so its direction is moot.
tasks:
  cutting:
    parameter_set: 2
    target_offset_m: 0.0
    target_offset_direction: approach_axis
    approach_axis_world: [0.0, 0.0, 1.0]
  grasping:
    parameter_set: 5
    target_offset_m: 0.0335
    target_offset_direction: view_ray
    approach_axis_world: [0.0, 0.0, 1.0]

# Ranges the adjusted parameters are clamped to (S 1-7 cm, H 0-15 cm, theta 5-85 deg).
ranges:
  bottom_radius_m: [0.01, 0.07]
  height_m: [0.0, 0.15]
  wall_angle_deg: [5.0, 85.0]

# Adjustment at sci = 1 (parameter moves by sci * this): S -2 cm, H +5 cm, theta +25 deg.
max_adjust:
  bottom_radius_m: -0.02
  height_m: 0.05
  wall_angle_deg: 25.0

threshold: 0.6            # ithresh: sci = 0 at ci = threshold
sigma: [0.4, 0.4, 0.4]    # guidance field std dev per device axis (normalized workspace)
d: [0.3, 0.3, 1.0]        # guidance weight per device axis; 1.0 on z, the camera's depth axis

# What is rendered follows what is set at these rates; a new target starts with H = 0.
rate_limits:
  bottom_radius_m_per_s: 0.05
  height_m_per_s: 0.05
  wall_angle_deg_per_s: 50.0
  guidance_gain_per_s: 2.0        # guidance gain ramps 0 -> 1 in 0.5 s
  target_m_per_s: 0.1             # small target moves (same object) are followed at this speed
  new_target_distance_m: 0.03     # a jump larger than this is a new target (H restarts at 0)
  proxy_max_speed_m_per_s: 1.0    # robot command chases the proxy at most this fast (world)
  force_n_per_s: 500.0            # largest change of the device force (0.5 N per 1 ms tick)
  release_time_s: 0.05            # a boundary switching off releases its force over ~this

# Haptic device limits; rendering values above them fail at load.
device:
  name: Geomagic Touch
  peak_force_n: 3.3
  continuous_force_n: 0.9
  continuous_window_s: 1.0     # the continuous rating holds for the moving average over this
  max_stiffness_n_per_m: 400.0
  max_damping_n_s_per_m: 4.0

# Force rendering, device frame (what the hand feels).
rendering:
  boundary_stiffness_n_per_m: 300.0
  boundary_damping_n_s_per_m: 1.0
  force_cap_n: 3.3
  guidance_force_cap_n: 0.5       # <= device.continuous_force_n (at load, in overrides, in the API)
  stylus_friction_n: 0.1          # the paper's small constant friction on the stylus (N)
  friction_velocity_m_s: 0.01     # ... tapered to 0 below this stylus speed (device m/s)

# p_world = R_world_device (scale (p_device - device_center_m)) + world_center_m.
# orientation camera_aligned (default): R follows the depth camera the operator watches
# (its configured extrinsics T_world_camera; the simulation's scene camera, or a real
# camera's calibration): device x -> the image's right, y -> the image's up, z -> toward
# the camera, so d = 1.0 on device z is the depth along the view. orientation fixed: R is
# R_world_device below (columns = world images of device x, y, z: x -> -y, y -> +z,
# z -> -x), also used where no camera pose is given (unit tests, benchmarks).
# Touch usable box ~160 x 120 x 70 mm, scale 4; robot commands are clamped to
# world_min_m..world_max_m in front of the arm.
workspace:
  orientation: camera_aligned
  R_world_device:
    - [0.0, 0.0, -1.0]
    - [-1.0, 0.0, 0.0]
    - [0.0, 1.0, 0.0]
  scale: [4.0, 4.0, 4.0]
  device_center_m: [0.0, 0.0, 0.0]
  world_center_m: [0.45, 0.0, 0.24]
  device_half_extent_m: [0.08, 0.06, 0.035]
  world_min_m: [0.31, -0.32, 0.0]
  world_max_m: [0.59, 0.32, 0.48]

# Intent confidence (SPEC 3): the intent tracker's segment and its tracking-loss rule
# (a blink keeps ci; ci = 0 after more than tracking_loss_s without a valid sample).
intent:
  window_s: 2.0                 # segment: the last round(window_s x rate) valid samples
  tracking_loss_s: 0.75
  restart_after_loss: false     # true: the segment also refills after such a loss
