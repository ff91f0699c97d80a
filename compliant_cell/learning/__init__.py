"""Learning from demonstration (paper section III-B): the method as pure functions."""

from .method import (
    AxesFit,
    Learned,
    LearnError,
    LearnerSettings,
    NoContact,
    Samples,
    Sector,
    chebyshev_direction,
    compliant_axes,
    learn,
    preprocess,
    sector_constraints,
)

__all__ = [
    "AxesFit", "Learned", "LearnError", "LearnerSettings", "NoContact", "Samples", "Sector",
    "chebyshev_direction", "compliant_axes", "learn", "preprocess", "sector_constraints",
]
