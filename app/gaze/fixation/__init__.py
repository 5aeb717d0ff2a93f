"""Online fixation filter (SPEC section 2): speed over a fixed time span against a
noise-adaptive threshold, a settling rule for the eye's post-saccadic wobble, and a
one-sample decision delay for saccade onsets.

The rule, for each *valid* sample ``i`` (both eyes tracked, finite x/y) at time ``t_i``.
Positions are screen px; with a :class:`~app.gaze.geometry.ScreenGeometry` every distance
is converted to degrees of visual angle with the local scale at sample ``i``
(:meth:`ScreenGeometry.deg_per_px_at`) and the ``*_deg``/``*_deg_s`` parameters apply;
without one, distances stay in px and the ``*_px``/``*_px_s`` ones apply.

1. **Segments.** A valid sample more than ``max_gap_s`` after the previous valid sample
   (or the first one) starts a new segment: data loss longer than that (a blink) ends the
   fixation; shorter dropouts are bridged.
2. **Speed** ``v_i``: the distance from the reference sample ``r`` divided by
   ``t_i - t_r``, where ``r`` is the latest earlier valid sample of the segment with
   ``t_r <= t_i - speed_span_s`` (8 ms), or the oldest one kept (the segment's first, at most
   :data:`SPEED_HISTORY` samples back) when none is that old. At rates below ``1 /
   speed_span_s`` (125 Hz) that is the previous sample; above it the speed is measured
   over about 8 ms whatever the rate, so sample noise does not grow with the rate. A
   sample with ``t_r == t_i`` (a repeated timestamp) has no speed. The *onset speed*
   ``w_i`` is the same with the shorter ``onset_span_s`` (5 ms; 0 turns it off): an
   average over 8 ms rises only as the eye has moved for a while, so at high rates it
   catches a saccade's start about 3 ms late and averages a post-saccadic wobble away;
   over 5 ms both show sooner. Below 200 Hz both spans reach the previous sample and the
   onset speed changes nothing. The *long speed* ``l_i`` is the same over the longer
   ``long_span_s`` (28 ms, about as long as the shortest saccades; 0 or not longer than
   ``speed_span_s`` turns it off), measured only where ``v_i``'s reference is the previous
   sample (125 Hz and below) and the long span reaches back past it (rule 6 uses it).
3. **Noise estimates**, robust and online, so one parameter set fits every tracker: ``s``,
   the lower median of the last ``noise_window`` squared speeds, and the *scatter* ``q``,
   the lower median of the squared distances of each sample from the mean of the
   ``scatter_baseline`` valid samples before it; the onset speed has its own ``s_w``, the
   long speed its own ``s_l``. Each
   is recomputed after each of its first ``noise_update_every`` records and then after
   every ``noise_update_every``-th (a saccade's few large values do not move it; it
   follows a change of noise within about ``noise_window`` samples); before any record it
   is ``noise_init_*``. The value used for sample ``i`` is the one in force before ``i``'s
   own record.
4. **Events.** Sample ``i`` is *fast* when ``v_i > T_i = max(saccade_speed_k * s,
   saccade_speed_floor)`` (3.5 x the noise, at least 20 deg/s), or its onset speed is by
   the same test against its own noise (``w_i > max(saccade_speed_k * s_w,
   saccade_speed_floor)``). It is an *event* (the eye moves: a saccade, or the start of a
   segment) when it starts a segment or is fast, with one exception that the decision
   delay (rule 6) allows: a fast sample that follows a window sample less than
   ``event_confirm_within_s`` (4 ms) earlier is only *tentative*, and it is *refuted* (no
   event: a window sample that is not calm, rule 5) when the next valid sample, also less
   than 4 ms later, is neither fast nor a segment's start. When samples come that close,
   successive speeds share most of their 8 ms span, so a real saccade is fast on
   consecutive samples and one fast sample alone was noise or a tracker glitch; at 250 Hz
   and below nothing changes. An event is labelled ``saccade``. The *window* is the run of
   non-event samples after the latest event; its centroid is the fixation estimate.
5. **Settling.** After an event the eye wobbles (post-saccadic oscillation, PSO) before it
   rests; those samples are slow enough to join the window but are not yet a fixation. A
   sample is *calm* when ``v <= min(settle_speed_k * s, settle_threshold_ratio * T)``: as
   still as the tracker's noise allows (6 x the noise) and clearly below the saccade
   threshold (0.8 x ``T``: a hysteresis, so that the wobble, which hovers just under
   ``T``, is not taken for rest; on a quiet tracker 6 x the noise alone lies above the 20
   deg/s floor), and its onset speed is calm by the same test against its own noise and
   threshold. The window is *settled* once one of its samples was calm with no sample that
   was not (nor an event) in the ``settle_calm_s`` (1 ms) before it, or once
   ``settle_time_s`` (20 ms) passed since the latest event. A window sample is
   ``fixation`` if its window is settled, ``saccade`` otherwise. This is the *online*
   label, final the moment the sample arrives; a lost sample is ``lost`` (estimate NaN)
   and leaves the state untouched. With the decision delay (rule 6), a calm sample settles
   the window only once the next valid sample confirms it.
6. **Decision delay** (``decision_delay_samples`` = 1, the default; 0 turns it off). A
   saccade's first sample is often still close when it arrives (the eye has only begun to
   move) and joins the window; only the next sample is fast. So the *final* label of valid
   sample ``j`` waits for the next valid sample ``k``: if ``j`` was labelled fixation, had
   window samples before it, and ``k`` is an event by its speed (rule 4), and ``j``'s offset
   from the centroid of the window before it, projected on the saccade's direction ``p_k -
   p_j``, exceeds ``onset_k * q`` (``q`` as used for ``k``), ``j``'s final label is
   ``saccade``; otherwise it is its online label. Which factor applies depends on what set
   ``k``'s saccade threshold (rule 4). Where the noise did (``saccade_speed_k * s`` above
   the floor: a noisy tracker), the eye has covered several noise widths before its speed is
   caught, so ``j`` was most likely moving already: ``onset_k`` = -0.5, an onset unless it
   lies clearly *behind* the centroid. Where the floor did (a quiet tracker), the speed is
   caught as the eye starts, so ``j`` is an onset only if it is already measurably *ahead*:
   ``onset_k_at_floor`` = 0.5 (half a scatter width), and, where ``j``'s own speed spans
   just the interval before it (its reference is the previous valid sample: 125 Hz and
   below), only if it also *moved* then: ``v_j >= onset_move_k * s`` (2 x the speed noise,
   ``s`` as used for ``j``; 0 turns it off). A sample that lies ahead of the centroid but
   got there earlier (a drift, or the noise of the sample before) is no onset; at 60 Hz one
   interval is 17 ms, long enough for a saccade's start to show in it. At higher rates
   ``v_j`` shares most of its span with ``k``'s and tells nothing more. Where the floor set
   the threshold but ``k``'s shorter speed span (the onset span, else the speed span)
   reaches back past ``j`` (above 200 Hz with the 5 ms span), the speed that caught ``k`` is
   an average over several intervals: the eye had moved for more than the last one when it
   was caught, and ``j`` is an onset if it lies ahead of the centroid at all
   (``onset_k_caught_late`` = 0; not behind it, as ``onset_k`` would allow, since a refuted
   glitch leaving that span makes ``k`` fast with ``j`` still at rest). *A saccade hidden in
   the noise*: where the noise set ``k``'s saccade threshold (``saccade_speed_k * s`` above
   the floor) and ``k``, not fast by its own speeds (rule 4), has a long speed (rule 2) that
   is fast by rule 4's test against its own noise (``l_k > max(saccade_speed_k * s_l,
   saccade_speed_floor)``), ``j``'s final label is ``saccade`` (the window goes on: this
   changes labels only). On a noisy tracker at a low rate a one-interval speed carries the
   full noise of two samples, and a saccade of a degree or two, spread over 3-4 intervals,
   stays below 3.5 x that noise on every one of them; over 28 ms the eye's displacement adds
   up while the noise of the two ends does not, so the long speed shows it (the gaze ``j``
   lies inside that span, one sample before its end: the latest sample whose label is not
   yet final). Above 125 Hz the 8 ms speed already averages several intervals, and on a
   quiet tracker the floor, not the noise, sets the threshold: there nothing changes. Under
   noise too large to show the post-saccadic wobble, the long span also holds a saccade's
   last samples not-fixation for about one span after it. *Settling is confirmed* the same
   way: a window sample ``j`` that met rule 5's calm test while its window was not yet
   settled is a fixation online, but if ``k`` is *restless* (it has a speed and is not calm,
   rule 5) the wobble went on: ``j``'s final label is ``saccade`` (unless ``settle_time_s``
   had passed) and ``j`` does not settle the window; otherwise it does. At 60 Hz a sample in
   the wobble right after a saccade can look as still as a fixation one; its successor tells
   them apart. Lost samples' labels are final at once. Latency added: one valid sample
   period (17 ms at 60 Hz, 1 ms at 1000 Hz), up to ``max_gap_s`` while samples are lost.
   ``push()`` still returns the undelayed estimate for the new sample (the runtime's
   fixation point does not wait) and carries the final label of the previous valid sample in
   ``prev_label`` / ``prev_t_s``. A tentative event (rule 4) is ``saccade`` online, with the
   window's centroid including it as its estimate; the next valid sample confirms it or
   refutes it (then its final label is the window's), and the onset test above treats it as
   an event (``j``'s label is final before ``k``'s status is). Rule 4's confirmation needs
   the decision delay: with ``decision_delay_samples`` 0 every fast sample is an event at
   once.

Why these parameters: every threshold is a physical quantity (deg/s, s) or a multiple of
a noise level the filter measures itself; the sample counts (``noise_window``,
``scatter_baseline``) only set how fast the noise estimates follow a change (512 samples:
0.5 s at 1000 Hz, 8.5 s at 60 Hz). The values were chosen by recording-wise
cross-validation on hand-labelled EyeLink data and checked on simulated recordings
(``bench/gaze_detectors.py`` and ``bench/gaze_lib/gaze_tune.py`` say which data chose
what). Times in
seconds; any rate (30-2000 Hz), irregular or fractional timestamps and dropped samples
are fine. Timestamps must be finite and non-decreasing.

The batch twin (:func:`label_recording`, :func:`filter_recording`) vectorizes the same
rule and gives bit-identical results: everything is computed with +, -, *, / and
comparisons of squared quantities (no ``sqrt``/``atan``, whose last bit differs between
libm and numpy), the window centroid is a difference of global running sums accumulated in
the same order, and the medians are order statistics.
"""

from app.gaze.fixation.batch import (
    BatchResult,
    filter_recording,
    final_labels_of,
    label_recording,
    lower_median_schedule,
)
from app.gaze.fixation.online import FixationFilter
from app.gaze.fixation.params import (
    FIXATION,
    LABEL_NAMES,
    LOST,
    SACCADE,
    SPEED_HISTORY,
    FixationConfig,
    FixationEstimate,
    Label,
)

__all__ = [
    "FIXATION",
    "LABEL_NAMES",
    "LOST",
    "SACCADE",
    "SPEED_HISTORY",
    "BatchResult",
    "FixationConfig",
    "FixationEstimate",
    "FixationFilter",
    "Label",
    "filter_recording",
    "final_labels_of",
    "label_recording",
    "lower_median_schedule",
]
