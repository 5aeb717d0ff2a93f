# Runtime: loop rates, watchdogs, robot command limits, recording, real-time priority.
# These restate the embedded defaults (app/runtime/config.py, the `runtime` section of the
# system config); edit a copy of configs/ and pass --config DIR, or override one key on
# the command line: --set runtime.robot_rate_hz=30
task: grasping                # the task the runtime starts with (its preset boundary)
haptic_rate_hz: 1000.0        # haptic tick (stylus -> controller -> force)
robot_rate_hz: 20.0           # robot commands, as in the paper
publish_rate_hz: 100.0        # snapshots to the console (shared memory), at least
publish_on_gaze: true         # and on every new gaze sample (console latency)
gaze_rate_hz: null            # gaze task's rate; null: the eye tracker's own rate
stylus_max_age_s: 0.005       # older stylus data -> zero force, robot holds
robot_max_step_m: 0.02        # largest change of the robot command per command
robot_max_speed_m_s: 0.3      # and its speed limit
robot_boundary_update_min_s: 0.005  # extra command when the boundary moves onto the held one
stats_window: 2000            # periods kept per loop for the p99 shown
recording:
  enabled: false              # on with `gazeguide demo --record STUDY`; off: no file written
  dir: runs                   # the runs folder (relative to the working directory)
  flush_interval_s: 0.05      # a kill -9 loses at most this much (<= 0.1)
  queue_max_batches: 256     # batches the core holds for a lagging recorder (~2.5 s); more are dropped, reported
  priority: 10                # recorder's SCHED_FIFO priority (below the core's), when granted
realtime:
  priority_enabled: true      # SCHED_FIFO when granted; warns and carries on if not
  priority: 50
  cpu_affinity: null          # e.g. [1]
  spin_s: 0.0003              # sleep until this long before a tick, then spin
study: default                # recordings are indexed under this study name
