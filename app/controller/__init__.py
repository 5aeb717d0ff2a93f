"""The paper's controller as a pure library (SPEC 3, 5, 6, 7): gaze features and intent
confidence (:mod:`.intent`), guidance field (:mod:`.guidance`), safety boundary and its
god-object proxy (:mod:`.boundary`), adjustment by confidence (:mod:`.adjust`), device <->
world mapping (:mod:`.workspace`) and the 1 kHz assist step (:mod:`.assist`).

No I/O, threads, clocks or globals; SI units; numpy only (scikit-learn only to fit).
"""

from app.controller.adjust import (
    BoundaryAdjust,
    BoundaryRanges,
    BoundaryRateLimiter,
    BoundaryRates,
    adjust_boundary,
    guidance_gain,
    scaled_confidence,
)
from app.controller.assist import (
    AssistController,
    AssistInput,
    AssistOutput,
    AssistSettings,
    assist_target,
    safe_output,
)
from app.controller.boundary import (
    BoundaryParams,
    ProxyRenderer,
    boundary_force,
    closest_allowed_point,
    is_allowed,
    penetration_depth,
)
from app.controller.guidance import combined_point, gf_max, guidance_strength, potential_weight
from app.controller.intent import (
    IntentEstimate,
    IntentModel,
    IntentModelError,
    IntentTracker,
    confidence_from_posterior,
    gaze_features,
)
from app.controller.workspace import WorkspaceMapping

__all__ = [
    "AssistController",
    "AssistInput",
    "AssistOutput",
    "AssistSettings",
    "BoundaryAdjust",
    "BoundaryParams",
    "BoundaryRanges",
    "BoundaryRateLimiter",
    "BoundaryRates",
    "IntentEstimate",
    "IntentModel",
    "IntentModelError",
    "IntentTracker",
    "ProxyRenderer",
    "WorkspaceMapping",
    "adjust_boundary",
    "assist_target",
    "boundary_force",
    "closest_allowed_point",
    "combined_point",
    "confidence_from_posterior",
    "gaze_features",
    "gf_max",
    "guidance_gain",
    "guidance_strength",
    "is_allowed",
    "penetration_depth",
    "potential_weight",
    "safe_output",
    "scaled_confidence",
]
