"""What the seed report publishes, quoted so results can be shown beside it.

These are the report's printed values (its "Results" section) and the
author's script's saved outputs (``shared/seed/script-facts.md``). They are
literature data for display, never inputs to a computation.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PublishedStep:
    """One channel's published step-response numbers.

    Attributes
    ----------
    channel : str
        altitude, roll, pitch or yaw.
    t98 : float
        The report's "settling time" (s): first time y >= 0.98, minus 1 s.
    overshoot_text : str
        The report's overshoot as printed (% or the word it uses).
    saved_overshoot_pct : float
        The script's saved overshoot (%), where the report prints only a word.
    """

    channel: str
    t98: float
    overshoot_text: str
    saved_overshoot_pct: float | None = None


#: The report's Results section, figure by figure.
PUBLISHED_STEPS = (
    PublishedStep("altitude", 2.510, "2.9683"),
    PublishedStep("roll", 1.933, "negligible", saved_overshoot_pct=-1.3728e-05),
    PublishedStep("pitch", 1.166, "0.0248"),
    PublishedStep("yaw", 2.576, "negligible", saved_overshoot_pct=-9.6514e-05),
)


def published_step(channel: str) -> PublishedStep:
    """Return the published numbers of ``channel``."""
    for step in PUBLISHED_STEPS:
        if step.channel == channel:
            return step
    raise ValueError(f"no published step response for channel {channel!r}")
