"""The paper's published numbers, kept in one place for side-by-side tables.

Only numbers quoted from the paper belong here; a policy or task it does not report is
absent rather than guessed.
"""

from __future__ import annotations

PAPER_SOURCE = (
    "the paper's main results table (success rate in %, Simple / Deep / Clear+Stack), "
    "as quoted in the project's evaluation issue (#8)"
)

PAPER_SUCCESS: dict[str, dict[str, float]] = {
    "nesy": {"simple_stack": 94.0, "deep_stack": 90.0, "clear_stack": 88.0},
    "despot": {"simple_stack": 86.0, "deep_stack": 78.0, "clear_stack": 76.0},
    "pomcp": {"simple_stack": 82.0, "deep_stack": 76.0, "clear_stack": 74.0},
}
"""policy -> task -> success rate (%) reported by the paper."""
