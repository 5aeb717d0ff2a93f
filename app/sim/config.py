"""Configuration of the simulation (``configs/sim.yaml``, the ``sim`` section of the
system config): scene seed, simulated eye, operator population, screen, arm controller,
trial detectors. All simulation."""

from __future__ import annotations

from pydantic import Field, field_validator

from app.config.base import ConfigModel


class EyeConfig(ConfigModel):
    """The simulated eye and eye tracker. Angles in degrees of visual angle."""

    rate_hz: float = Field(60.0, ge=30.0, le=120.0)
    noise_deg: float = Field(0.2, ge=0.0, le=2.0)  # tracker noise, sd per axis
    drift_deg_per_sqrt_s: float = Field(0.1, ge=0.0, le=2.0)  # fixational drift (random walk)
    microsaccade_rate_hz: float = Field(1.2, ge=0.0, le=5.0)
    microsaccade_amplitude_deg: float = Field(0.3, ge=0.0, le=1.5)
    saccade_speed_deg_per_s: float = Field(350.0, ge=50.0, le=900.0)
    fixation_duration_s: tuple[float, float] = (0.25, 0.6)  # scanning fixations, uniform
    blink_interval_s: float = Field(4.0, ge=0.5, le=60.0)  # mean, exponential
    blink_duration_s: float = Field(0.15, ge=0.05, le=0.5)
    loss_rate_per_min: float = Field(0.5, ge=0.0, le=30.0)  # tracking losses
    loss_duration_s: tuple[float, float] = (0.3, 1.2)
    scan_duration_s: float = Field(2.0, ge=0.0, le=20.0)  # looking around before the look-ahead
    look_ahead_s: float = Field(3.0, ge=0.0, le=10.0)  # fixating the target before the reach
    glance_interval_s: float = Field(2.5, ge=0.3, le=30.0)  # mean, during the reach
    glance_duration_s: float = Field(0.3, ge=0.1, le=2.0)


class ScreenConfig(ConfigModel):
    """The simulated operator's screen: resolution (px), size (cm) and viewing distance
    (cm). Where the camera image is drawn on it is the gaze config's ``video_pane`` (the
    one placement both the simulated eye and the gaze pipeline use)."""

    width_px: int = Field(1920, ge=320)
    height_px: int = Field(1080, ge=240)
    width_cm: float = Field(53.1, gt=0)
    height_cm: float = Field(29.9, gt=0)
    distance_cm: float = Field(60.0, gt=0)


class OperatorPopulation(ConfigModel):
    """Simulated participants: each one's parameters are drawn from these (seeded).

    ``(mean, sd)`` pairs; draws are clipped to sensible ranges. Depth is along the
    camera's optical axis (what the video does not show well).
    """

    depth_error_sd_m: tuple[float, float] = (0.025, 0.008)  # per attempt, of the belief
    depth_bias_m: tuple[float, float] = (0.0, 0.01)
    lateral_error_sd_m: tuple[float, float] = (0.006, 0.002)
    hand_stiffness_n_per_m: tuple[float, float] = (60.0, 15.0)  # arm impedance, device frame
    hand_mass_kg: tuple[float, float] = (0.25, 0.05)
    hand_damping_ratio: tuple[float, float] = (0.8, 0.1)
    reach_speed_m_s: tuple[float, float] = (0.06, 0.015)  # device frame
    arrive_tolerance_m: tuple[float, float] = (0.008, 0.002)  # world, perceived
    dwell_s: tuple[float, float] = (0.4, 0.1)
    correction_gain_per_s: tuple[float, float] = (1.5, 0.4)  # visual correction (image plane)
    retry_error_shrink: tuple[float, float] = (0.6, 0.1)  # belief error kept after a miss
    clearance_m: float = Field(0.06, ge=0.0, le=0.3)  # over obstacles, world


class ArmConfig(ConfigModel):
    """Simulated arm controller."""

    ik_period_s: float = Field(0.01, ge=0.001, le=0.05)
    max_tool_speed_m_s: float = Field(0.4, gt=0.0, le=2.0)
    ik_damping_m: float = Field(0.02, gt=0.0, le=0.5)
    # joint position servos (kp = J w^2, kv = 2 zeta J w from each joint's armature J);
    # their tracking error is what the tool adds beyond its command
    servo_natural_freq_rad_s: float = Field(50.0, ge=5.0, le=120.0)
    servo_damping_ratio: float = Field(1.0, ge=0.3, le=3.0)


class DetectorConfig(ConfigModel):
    """Trial success/failure detectors (simulation)."""

    timeout_s: float = Field(60.0, gt=0.0)
    obstacle_tolerance_m: float = Field(0.015, gt=0.0)
    obstacle_tilt_tolerance_deg: float = Field(10.0, gt=0.0)
    lift_success_m: float = Field(0.05, gt=0.0)  # ball raised this far above rest, in hand
    ball_off_stand_m: float = Field(0.03, gt=0.0)  # ball centre this far below/off its rest
    cut_max_offset_m: float = Field(0.012, gt=0.0)  # cutting point to the strip's plane
    # the strip shoved along its normal farther than this, or pressed down on its edge
    # (a blade came down on it: the paper bends) farther than that, with the scissors
    # open, is a failure (the strip pushed off its place)
    strip_push_tolerance_m: float = Field(0.02, gt=0.0, le=0.05)
    strip_press_tolerance_m: float = Field(0.005, gt=0.0, le=0.03)
    scissors_closed_rad: float = Field(0.08, ge=0.0)


class TrialGazeFilters(ConfigModel):
    """Gaze-to-target filters (SPEC 4, beyond the paper) switched on while the gaze is
    the simulated eye's, for each filter ``gaze.target`` leaves off (null): the simulated
    camera sees the hand occlude the target on the final approach, and glances land on
    the bare table. A value set in ``gaze.target`` wins. None = off."""

    ee_exclusion_radius_px: float | None = Field(25.0, ge=0.0)
    object_min_height_m: float | None = Field(0.02, ge=0.0)  # above the table (z = 0)


class PersonConfig(ConfigModel):
    """A person at a browser as the operator (``SetOperator("person")``): the mouse over
    the camera image is the gaze, stylus displacements move a virtual stylus."""

    # no mouse position for longer -> the tracker reports lost samples (as a real
    # tracker does when the eyes leave the screen)
    gaze_timeout_s: float = Field(0.5, gt=0.0, le=5.0)
    # the virtual stylus stays in the device's usable box around the device origin
    # (device frame, m; a Geomagic Touch's, as the controller's default workspace)
    stylus_half_extent_m: tuple[float, float, float] = (0.08, 0.06, 0.035)
    # velocity = low-pass of the finite difference (a browser sends steps at ~30-60 Hz;
    # a raw 1 ms difference would spike)
    stylus_velocity_tau_s: float = Field(0.03, gt=0.0, le=1.0)

    @field_validator("stylus_half_extent_m")
    @classmethod
    def _positive(cls, v):
        if any(not (x > 0.0) for x in v):
            raise ValueError(f"every half extent must be > 0 m, got {v!r}")
        return v


class SimConfig(ConfigModel):
    """Everything the simulated device set needs (``configs/sim.yaml``)."""

    physics_timestep_s: float = Field(0.002, ge=0.0005, le=0.004)
    seed: int = Field(0, ge=0)  # scene layout of the first trial (demo, serve)
    participant: int | None = None  # None: drawn from the trial seed
    eye: EyeConfig = EyeConfig()
    screen: ScreenConfig = ScreenConfig()
    operator: OperatorPopulation = OperatorPopulation()
    arm: ArmConfig = ArmConfig()
    detectors: DetectorConfig = DetectorConfig()
    trial_gaze_filters: TrialGazeFilters = TrialGazeFilters()
    person: PersonConfig = PersonConfig()
