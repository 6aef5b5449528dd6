"""The paper's published numbers, kept in one place for side-by-side tables.

Only numbers quoted from the paper belong here; a policy or task it does not report is
absent rather than guessed.
"""

from __future__ import annotations

PAPER_SOURCE = (
    "the paper's main results table (success rate in %, Simple / Deep / Clear+Stack), "
    "as quoted in the project's evaluation issue (#8), and its YCB Complex Stack table, "
    "as quoted in the neural-symbolic baselines issue (#17); the SAC and end-to-end rows as "
    "quoted in the learning baselines issue (#18)"
)

PAPER_SUCCESS: dict[str, dict[str, float]] = {
    "nesy": {"simple_stack": 94.0, "deep_stack": 90.0, "clear_stack": 88.0, "complex_stack": 88.0},
    "despot": {"simple_stack": 86.0, "deep_stack": 78.0, "clear_stack": 76.0},
    "pomcp": {"simple_stack": 82.0, "deep_stack": 76.0, "clear_stack": 74.0},
    "sac": {"simple_stack": 68.0, "deep_stack": 66.0, "clear_stack": 62.0},  # quoted in issue 18
    # the Complex Stack table's other rows: "no information gathering", "perfect
    # perception", "traditional planner" (plan once on thresholded perception), the
    # neural-symbolic baselines and the neural end-to-end policy (issue 18's, quoted
    # there); NS-CL is not built here, so its row reads "not built"
    "nesy-noinfo": {"complex_stack": 78.0},
    "oracle": {"complex_stack": 94.0},
    "symbolic-threshold": {"complex_stack": 86.0},
    "ltn": {"complex_stack": 75.0},
    "predinet": {"complex_stack": 78.0},
    "ns-cl": {"complex_stack": 72.0},
    "ns-vqa": {"complex_stack": 70.0},
    "end-to-end": {"complex_stack": 58.0},
}
"""policy -> task -> success rate (%) reported by the paper."""

PAPER_TAU_PLAN: dict[str, float] = {"claimed": 0.73, "closed_form": 0.21}
"""The paper's optimal ``tau_plan``: the value it claims (and uses), and what its own closed
form for the optimum gives with its fitted constants."""

PAPER_TAU_SETTING = "tau_plan"
"""The policy setting that is the paper's tau (the NeSy policy's certainty threshold): a sweep
of it is set beside :data:`PAPER_TAU_PLAN`, and written tau, as the paper writes it."""

PAPER_TAU_SOURCE = (
    "both as quoted in the sensor-only comparison issue (#19); the closed form and its constants are "
    "not in this repository, so 0.21 is printed as quoted, not recomputed"
)
