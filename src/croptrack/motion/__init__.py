"""Motion models: how a track's box is predicted from frame to frame, chosen by name.

`TrackerConfig.motion.model` names one of MOTION_MODELS; a new model is one class (the
`MotionModel` protocol, built as `Model(config)`) and one line,
`MOTION_MODELS.register("name", Model)`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from croptrack.motion.base import MotionModel
from croptrack.registry import Registry

if TYPE_CHECKING:
    from croptrack.config import TrackerConfig

MOTION_MODELS: Registry[Any] = Registry("motion model")
MOTION_MODELS.register("velocity", "croptrack.motion.constant_velocity:ConstantVelocity")
MOTION_MODELS.register("position", "croptrack.motion.constant_position:ConstantPosition")
MOTION_MODELS.register("flow", "croptrack.motion.dense_flow:DenseFlowMotion")


def motion_model_names() -> tuple[str, ...]:
    """Every registered motion model's name (nothing is imported)."""
    return MOTION_MODELS.names()


def build_motion_model(config: TrackerConfig) -> MotionModel:
    """The configured motion model."""
    return MOTION_MODELS.get(config.motion.model)(config)


__all__ = ["MOTION_MODELS", "MotionModel", "build_motion_model", "motion_model_names"]
