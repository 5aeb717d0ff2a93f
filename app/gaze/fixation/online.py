"""The online fixation filter: one sample at a time (rule: :mod:`app.gaze.fixation`)."""

from __future__ import annotations

import math

from app.devices.base import GazeSample
from app.gaze.fixation.params import (
    SPEED_HISTORY,
    FixationConfig,
    FixationEstimate,
    Label,
    UnitScales,
)
from app.gaze.geometry import ScreenGeometry


def _lower_median(ring: list[float], count: int, window: int) -> float:
    """The lower median of a ring of ``window`` records after ``count`` of them (rule 3:
    the first ``count`` while it is not full yet)."""
    vals = sorted(ring) if count >= window else sorted(ring[:count])
    return vals[(len(vals) - 1) // 2]


class FixationFilter:
    """The online filter. ``push()`` one sample at a time (plain floats, O(1), no numpy).

    Example::

        f = FixationFilter(FixationConfig())
        est = f.push(0.0, 512.0, 384.0, True)
    """

    __slots__ = ("config", "geometry", "_u", "_ring", "_nspeeds", "_s2", "_dring", "_ndev",
                 "_d2", "_hx", "_hy", "_nvalid", "_sx", "_sy", "_sx0", "_sy0", "_n",
                 "_t_start", "_t_event", "_t_restless", "_settled", "_t_prev", "_t_last", "_x_prev",
                 "_y_prev", "_have_prev", "_ref_t", "_ref_x", "_ref_y", "_nref", "_ox",
                 "_oy", "_o_ok", "_prev_fix", "_pending", "_prev_pending", "_prev_ev",
                 "_tentative", "_tent_sx", "_tent_sy", "_confirm_events", "_oring", "_nospeeds",
                 "_so2", "_prev_speed2", "_prev_s2", "_prev_adjacent", "_lring", "_nlspeeds",
                 "_sl2")  # fmt: skip

    def __init__(
        self, config: FixationConfig | None = None, *, geometry: ScreenGeometry | None = None
    ):
        self.config = config if config is not None else FixationConfig()
        self.geometry = geometry
        self._u = UnitScales(self.config, geometry)
        cfg = self.config
        self._confirm_events = cfg.event_confirm_within_s > 0.0 and cfg.decision_delay_samples > 0
        self._ring = [0.0] * self.config.noise_window
        self._dring = [0.0] * self.config.noise_window
        self._oring = [0.0] * self.config.noise_window
        self._lring = [0.0] * self.config.noise_window
        self._hx = [0.0] * self.config.scatter_baseline
        self._hy = [0.0] * self.config.scatter_baseline
        self._ref_t = [0.0] * SPEED_HISTORY
        self._ref_x = [0.0] * SPEED_HISTORY
        self._ref_y = [0.0] * SPEED_HISTORY
        self.reset()

    def reset(self) -> None:
        """Forget everything (window, noise estimates, running sums)."""
        self._nspeeds = 0
        self._s2 = self._u.speed_init2
        self._nospeeds = 0  # ... and of the onset-span speed (rule 2)
        self._so2 = self._u.speed_init2
        self._nlspeeds = 0  # ... and of the long-span speed (rule 6)
        self._sl2 = self._u.speed_init2
        self._ndev = 0
        self._d2 = self._u.scatter_init2
        self._nvalid = 0  # valid samples since reset
        self._sx = 0.0  # global running sums of valid x, y (see the package docstring)
        self._sy = 0.0
        self._sx0 = 0.0  # the running sums just before the window's first sample
        self._sy0 = 0.0
        self._n = 0  # samples in the window (0 right after an event)
        self._t_start = 0.0
        self._t_event = 0.0  # time of the latest event sample (rule 4)
        self._t_restless = 0.0  # ... of the latest event or window sample not calm (rule 5)
        self._settled = False
        self._t_prev = -math.inf  # time of the previous valid sample
        self._t_last = -math.inf  # time of the previous sample of any kind
        self._x_prev = 0.0
        self._y_prev = 0.0
        self._have_prev = False
        self._nref = 0  # valid samples of this segment, up to SPEED_HISTORY (rule 2)
        self._ox = 0.0  # previous valid sample's offset from the window before it (px)
        self._oy = 0.0
        self._o_ok = False  # ... defined (it joined a window that had samples)
        self._prev_fix = False  # the previous valid sample's online label was fixation
        self._prev_speed2 = 0.0  # ... its squared speed and the noise it met (0: none) ...
        self._prev_s2 = 0.0
        self._prev_adjacent = False  # ... measured from the sample just before it
        self._pending = False  # ... it was calm and would settle the window (rule 6) ...
        self._prev_pending = False  # ... and its fixation label rests on that alone
        self._prev_ev = False  # the previous valid sample was fast or started a segment
        self._tentative = False  # ... it was fast after a window sample: unconfirmed yet
        self._tent_sx = 0.0  # ... the running sums with it (the window restarts there)
        self._tent_sy = 0.0

    @property
    def speed_noise(self) -> float:
        """The current speed-noise estimate ``s`` (deg/s with a geometry, else px/s)."""
        return math.sqrt(self._s2)

    @property
    def scatter(self) -> float:
        """The current scatter estimate ``q`` (deg with a geometry, else px)."""
        return math.sqrt(self._d2)

    def push_sample(self, sample: GazeSample) -> FixationEstimate:
        """Feed a :class:`~app.devices.base.GazeSample` (valid = both eyes tracked)."""
        return self.push(
            sample.t_s, sample.x_px, sample.y_px, sample.left_valid and sample.right_valid
        )

    def push(self, t_s: float, x_px: float, y_px: float, valid: bool = True) -> FixationEstimate:
        """Feed one sample (time s, screen px, tracker validity) and get the estimate."""
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f"timestamp must be finite, got {t_s!r}")
        if t_s < self._t_last:
            raise ValueError(f"timestamps must not decrease: {t_s!r} after {self._t_last!r}")
        self._t_last = t_s
        x = float(x_px)
        y = float(y_px)
        if not (valid and math.isfinite(x) and math.isfinite(y)):
            return FixationEstimate(math.nan, math.nan, False, 0.0, "lost")
        u = self._u
        cfg = self.config
        scale2 = u.scale2(x, y)
        s2 = self._s2
        d2 = self._d2
        window = cfg.noise_window
        every = cfg.noise_update_every
        self._scatter_record(x, y, scale2, window, every)
        # rule 1-2: a new segment after a gap; else the speed over >= speed_span_s
        if not (self._have_prev and t_s - self._t_prev <= cfg.max_gap_s):
            self._nref = 0
        event = True
        has_speed = False
        speed2 = 0.0
        still = False  # at rest by its speed(s) (rule 5)
        adjacent = False  # the speed's reference is the previous valid sample
        short_adjacent = False  # ... that of the shorter span (rule 6)
        s2_met = 0.0
        long_fast = False  # the long span says the previous valid sample was a saccade's
        nref = self._nref
        if nref:
            rt, rx, ry = self._ref_t, self._ref_x, self._ref_y
            j0 = self._nvalid - 2  # ring index of the previous valid sample (nvalid counts i)
            limit = t_s - cfg.speed_span_s
            limit_onset = t_s - cfg.onset_span_s
            k = j0 % SPEED_HISTORY
            ko = -1
            for back in range(nref):
                k = (j0 - back) % SPEED_HISTORY
                if ko < 0 and rt[k] <= limit_onset:
                    ko = k
                if rt[k] <= limit:
                    break
            if ko < 0:
                ko = k
            adjacent = k == j0 % SPEED_HISTORY
            short_adjacent = ko == j0 % SPEED_HISTORY if u.onset_span else adjacent
            dt = t_s - rt[k]
            if dt > 0.0:
                has_speed = True
                s2_met = s2
                ex = x - rx[k]
                ey = y - ry[k]
                speed2 = (ex * ex + ey * ey) * scale2 / (dt * dt)
                threshold2 = max(u.saccade_k2 * s2, u.saccade_floor2)
                event = speed2 > threshold2
                still = speed2 <= min(u.settle_k2 * s2, u.settle_ratio2 * threshold2)
                ring = self._ring  # record after use: strictly causal
                ring[self._nspeeds % window] = speed2
                self._nspeeds += 1
                c = self._nspeeds
                if c <= every or c % every == 0:
                    self._s2 = _lower_median(ring, c, window)
                dto = t_s - rt[ko]
                if u.onset_span and dto > 0.0:  # rule 4: fast over the onset span too
                    ex = x - rx[ko]
                    ey = y - ry[ko]
                    speed2_o = (ex * ex + ey * ey) * scale2 / (dto * dto)
                    threshold2_o = max(u.saccade_k2 * self._so2, u.saccade_floor2)
                    event = event or speed2_o > threshold2_o
                    still = still and speed2_o <= min(
                        u.settle_k2 * self._so2, u.settle_ratio2 * threshold2_o
                    )
                    oring = self._oring
                    oring[self._nospeeds % window] = speed2_o
                    self._nospeeds += 1
                    c = self._nospeeds
                    if c <= every or c % every == 0:
                        self._so2 = _lower_median(oring, c, window)
                if adjacent and u.long_span:  # rule 6: a saccade the speed did not catch
                    long_fast = self._long_span_fast(x, y, t_s, scale2, j0, nref, s2)
                    long_fast = long_fast and not event
            else:
                event = False  # a repeated timestamp: no speed, joins as it is
        slot = (self._nvalid - 1) % SPEED_HISTORY
        self._ref_t[slot] = t_s
        self._ref_x[slot] = x
        self._ref_y[slot] = y
        self._nref = min(nref + 1, SPEED_HISTORY)
        close = t_s - self._t_prev < cfg.event_confirm_within_s
        if self._tentative:  # rule 4: this sample decides the previous one's event status
            self._resolve(event or not close)
        # rule 6: the previous valid sample was a saccade onset
        revise = False
        if event and has_speed and self._prev_fix and self._o_ok and cfg.decision_delay_samples:
            dx = x - self._x_prev
            dy = y - self._y_prev
            step2 = (dx * dx + dy * dy) * scale2
            a = (self._ox * dx + self._oy * dy) * scale2  # projection * |step| (unit^2)
            at_floor = u.saccade_k2 * s2 <= u.saccade_floor2
            at_start = at_floor and short_adjacent
            if not at_floor:  # the noise set the threshold
                k, k2 = u.onset_k, u.onset_k2
            elif at_start:  # the floor did, over the last interval: caught as it starts
                k, k2 = u.onset_floor_k, u.onset_floor_k2
            else:  # the floor did, over a span reaching back past j: caught late
                k, k2 = u.onset_late_k, u.onset_late_k2
            r2 = k2 * d2 * step2
            revise = (a > 0.0 and a * a > r2) if k >= 0 else (a >= 0.0 or a * a < r2)
            if revise and at_start and self._prev_adjacent:
                revise = self._prev_speed2 >= u.onset_move_k2 * self._prev_s2  # j moved too
        # rule 6: the previous sample's calm settles the window unless this one is restless
        restless = has_speed and (event or not still)
        unconfirmed = self._prev_pending and restless
        if self._pending and not restless:
            self._settled = True
        self._pending = False
        self._prev_pending = False
        prev_label: Label | None = None
        prev_t = math.nan
        if self._have_prev:
            prev_t = self._t_prev
            saccade = revise or unconfirmed or long_fast or not self._prev_fix
            prev_label = "saccade" if saccade else "fixation"
        n = self._n
        if not event and n:  # offset from the window before this sample (rule 6)
            self._ox = x - (self._sx - self._sx0) / n
            self._oy = y - (self._sy - self._sy0) / n
        self._sx += x
        self._sy += y
        self._have_prev = True
        self._prev_speed2 = speed2
        self._prev_s2 = s2_met
        self._prev_adjacent = adjacent
        self._t_prev = t_s
        self._x_prev = x
        self._y_prev = y
        tentative = event and has_speed and close and not self._prev_ev and self._confirm_events
        self._prev_ev = event
        if tentative:  # rule 4: an event only if the next sample confirms it
            self._tentative = True
            self._tent_sx = self._sx
            self._tent_sy = self._sy
            self._prev_fix = False
            m = n + 1
            return FixationEstimate(
                (self._sx - self._sx0) / m,
                (self._sy - self._sy0) / m,
                False,
                t_s - self._t_start,
                "saccade",
                prev_label,
                prev_t,
            )
        if event:  # rule 4: the window starts again after this sample
            self._sx0 = self._sx
            self._sy0 = self._sy
            self._n = 0
            self._settled = False
            self._t_event = t_s
            self._t_restless = t_s
            self._o_ok = False
            self._prev_fix = False
            return FixationEstimate(x, y, False, 0.0, "saccade", prev_label, prev_t)
        if not n:
            self._t_start = t_s
        self._o_ok = n > 0
        n += 1
        self._n = n
        calm_long = False
        if has_speed and still:
            calm_long = t_s - self._t_restless >= cfg.settle_calm_s
        else:
            self._t_restless = t_s
        timed = t_s - self._t_event >= cfg.settle_time_s
        if calm_long and not self._settled:
            if cfg.decision_delay_samples:
                self._pending = True
                self._prev_pending = not timed
            else:
                self._settled = True
        fixating = self._settled or calm_long or timed
        self._prev_fix = fixating
        return FixationEstimate(
            (self._sx - self._sx0) / n,
            (self._sy - self._sy0) / n,
            fixating,
            t_s - self._t_start,
            "fixation" if fixating else "saccade",
            prev_label,
            prev_t,
        )

    def _long_span_fast(
        self, x: float, y: float, t_s: float, scale2: float, j0: int, nref: int, s2: float
    ) -> bool:
        """Rule 6's long span, for a sample whose speed spans the one interval before it:
        its speed over >= ``long_span_s`` (if that reaches back past the previous valid
        sample), recorded against its own noise; True if it is fast while the noise
        (``s2``, the main speed's) set the saccade threshold."""
        u = self._u
        cfg = self.config
        rt = self._ref_t
        limit = t_s - cfg.long_span_s
        k = j0 % SPEED_HISTORY
        for back in range(nref):
            k = (j0 - back) % SPEED_HISTORY
            if rt[k] <= limit:
                break
        if k == j0 % SPEED_HISTORY:
            return False
        dt = t_s - rt[k]
        ex = x - self._ref_x[k]
        ey = y - self._ref_y[k]
        speed2 = (ex * ex + ey * ey) * scale2 / (dt * dt)
        fast = speed2 > max(u.saccade_k2 * self._sl2, u.saccade_floor2)
        window = cfg.noise_window
        every = cfg.noise_update_every
        ring = self._lring
        ring[self._nlspeeds % window] = speed2
        self._nlspeeds += 1
        c = self._nlspeeds
        if c <= every or c % every == 0:
            self._sl2 = _lower_median(ring, c, window)
        return fast and u.saccade_k2 * s2 > u.saccade_floor2

    def _resolve(self, confirmed: bool) -> None:
        """Rule 4: the previous valid sample, fast after a window sample, is an event
        (the window restarts after it) or, refuted, a restless window sample."""
        self._tentative = False
        t = self._t_prev
        if confirmed:
            self._sx0 = self._tent_sx
            self._sy0 = self._tent_sy
            self._n = 0
            self._settled = False
            self._t_event = t
            self._t_restless = t
            self._o_ok = False
            self._prev_fix = False
            return
        self._o_ok = True
        self._n += 1
        self._t_restless = t
        self._prev_fix = self._settled or t - self._t_event >= self.config.settle_time_s

    def _scatter_record(self, x: float, y: float, scale2: float, window: int, every: int):
        """Rule 3: distance to the mean of the previous ``scatter_baseline`` valid samples."""
        L = self.config.scatter_baseline
        nv = self._nvalid
        j = nv % L
        if nv >= L:
            ex = x - (self._sx - self._hx[j]) / L
            ey = y - (self._sy - self._hy[j]) / L
            dring = self._dring
            dring[self._ndev % window] = (ex * ex + ey * ey) * scale2
            self._ndev += 1
            c = self._ndev
            if c <= every or c % every == 0:
                self._d2 = _lower_median(dring, c, window)
        self._hx[j] = self._sx
        self._hy[j] = self._sy
        self._nvalid = nv + 1
