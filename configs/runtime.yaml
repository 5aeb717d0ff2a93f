# Runtime: loop rates, watchdogs, robot command limits, recording, real-time priority.
# These restate the embedded defaults (app/runtime/config.py); edit a copy, or override
# one key on the command line: --set robot_rate_hz=30
haptic_rate_hz: 1000.0        # haptic tick (stylus -> controller -> force)
robot_rate_hz: 20.0           # robot commands, as in the paper
publish_rate_hz: 100.0        # snapshots to the console (shared memory), at least
publish_on_gaze: true         # and on every new gaze sample (console latency)
gaze_rate_hz: null            # null: the eye tracker's own rate
stylus_max_age_s: 0.005       # older stylus data -> zero force, robot holds
gaze_max_age_s: 0.75          # no valid gaze for longer -> confidence 0 (SPEC 3)
robot_max_step_m: 0.02        # largest change of the robot command per command
robot_max_speed_m_s: 0.3      # and its speed limit
robot_boundary_update_min_s: 0.005  # extra command when the boundary moves onto the held one
depth_patch_radius_px: 2      # depth neighbourhood under a fixation
stats_window: 2000            # periods kept per loop for the p99 shown
recording:
  enabled: true
  dir: runs                   # <dir>/<study>/study.sqlite and the traces beside it
  flush_interval_s: 0.05      # a kill -9 loses at most this much (<= 0.1)
  queue_max_batches: 256
realtime:
  priority_enabled: true      # SCHED_FIFO when granted; warns and carries on if not
  priority: 50
  cpu_affinity: null          # e.g. [1]
  spin_s: 0.0003              # sleep until this long before a tick, then spin
devices:                      # what the runtime drives (gazeguide serve)
  type: sim                   #   sim: the MuJoCo simulation (SIMULATION); fake: no physics
  task: grasping
  seed: 0
study: default                # recordings are indexed under this study name
