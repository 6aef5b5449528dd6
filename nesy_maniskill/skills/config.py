"""The skills' vocabulary of failures (:class:`Failure`) and their tunable numbers (:class:`SkillConfig`)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from nesy_maniskill.tasks.scenes import TABLE_REGION

REFINE_MODES: tuple[str, ...] = ("auto", "always", "never")
"""When a pick looks with the wrist camera before it grasps (:attr:`SkillConfig.refine`)."""


class Failure(StrEnum):
    """Why a skill failed: the fixed vocabulary of :attr:`ActionOutcome.failure`."""

    UNREACHABLE = "unreachable"  # no collision-free arm configuration reaches the pose
    PLANNING_TIMEOUT = "planning_timeout"  # reachable, but no collision-free path was found in time
    COLLISION = "collision"  # the arm was blocked while moving (tracking error)
    GRASP_MISSED = "grasp_missed"  # the fingers closed on nothing
    GRASP_SLIPPED = "grasp_slipped"  # the object was lost after it had been grasped
    NOT_HOLDING = "not_holding"  # place asked for an object the hand does not hold
    ALREADY_HOLDING = "already_holding"  # pick/push asked for while the hand is full
    TOO_WIDE = "too_wide"  # no side of the object fits between the open fingers
    NO_FREE_SPOT = "no_free_spot"  # place on the table found no free space
    MISSED_TARGET = "missed_target"  # reported success, but the object is not where asked (benchmarks)


@dataclass(frozen=True)
class SkillConfig:
    """Tunable numbers of the skills (m, rad, control steps)."""

    grasp_depth: float = 0.025  # how far below the top of a tall object the TCP closes
    width_margin: float = 0.008  # an object side must be this much narrower than the opening
    clearance: float = 0.05  # vertical clearance over every estimated object while carrying
    release_gap: float = 0.008  # gap between the held object's bottom and the surface at release
    retreat: float = 0.08  # how far the hand rises after releasing
    approach: float = 0.06  # the hand comes down onto a grasp / release / push from this high above
    lift: float = 0.12  # how far a grasped object is lifted straight up
    contact_margin: float = 0.004  # obstacle margin for those last straight centimetres
    reach_tilt: float = 0.4  # grasps at the edge of the workspace may tilt this much (rad)
    reach_roll: float = 0.25  # the last resort there: a grasp rolled about the TCP x axis (rad)
    place_tilt: float = 0.15  # and placements this much (the object tilts with the hand)
    max_tcp_z: float = 0.62  # carrying heights are capped here (reach)
    # look_closer's viewpoints (skills.geometry.viewpoints): the wrist camera stays at least
    # view_height (along its axis) from the object's nearest point, looks from view_tilts
    # off vertical (first choice first; straight down is the last resort), and is far enough
    # that the object's box, grown by view_margin_stds of the estimate's position std, spans
    # at most view_fill of the image's narrowest half-angle (its tangent)
    view_height: float = 0.16
    view_tilts: tuple[float, ...] = (0.75, 0.5)
    view_fill: float = 0.8
    view_margin_stds: float = 2.0
    close_steps: int = 10
    open_steps: int = 6
    settle_steps: int = 3  # control steps held at the end of every motion before checking it
    tracking_tol: float = 0.06  # max joint error (rad) after settling; more means blocked
    planning_margin: float = 0.01  # obstacle boxes are grown by this for planning
    # RRTConnect's budget counts samples, never seconds (a seed must plan the same path on
    # a busy machine): rrt_samples on the first try, rrt_growth times more on each retry
    rrt_samples: int = 300
    rrt_tries: int = 2
    rrt_growth: int = 4
    park: bool = True  # end each skill out of the scene camera's view
    park_position: tuple[float, float, float] = (-0.30, 0.0, 0.45)
    table_region: tuple[tuple[float, float], tuple[float, float]] = TABLE_REGION
    step_through_env: bool = False
    # The execution error of the resting pose a place / push reports (stds of x, y, z in m,
    # yaw in rad): the RMS error against the true resting pose measured by `bench placement`
    # (docs/results/placement.json: 146 places, 45 pushes, Panda and UR5, YCB, true poses
    # as estimates), rounded up and the same along x and y: places 2.7 / 1.8 / 1.0 mm and
    # 4.7 deg, pushes 7.1 / 10.8 / 0.1 mm and 11.8 deg.
    place_std: tuple[float, float, float, float] = (0.003, 0.003, 0.001, 0.087)
    push_std: tuple[float, float, float, float] = (0.011, 0.011, 0.001, 0.21)
    # Look, then grasp: a pick whose grasp odds (planning.tolerance.grasp_odds) are below
    # refine_below first takes a wrist view and grasps on the refined estimate ("auto");
    # "always" looks before every pick, "never" never does. A pick can look only where the
    # skills were given a refiner (SkillLibrary(refiner=...)). refine_below is a prior, to
    # be tuned on seeds 5000-5049.
    refine: str = "auto"
    refine_below: float = 0.95
    # a grasp is felt: the fingers' width must read within this of the object's estimated
    # width between the pads (m), after closing and after lifting
    feel_tol: float = 0.015

    def __post_init__(self) -> None:
        if self.refine not in REFINE_MODES:
            raise ValueError(f"refine must be one of {REFINE_MODES}, got {self.refine!r}")
        if not 0.0 <= self.refine_below <= 1.0:
            raise ValueError(f"refine_below is a probability, got {self.refine_below}")
