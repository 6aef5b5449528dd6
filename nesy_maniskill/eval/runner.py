"""``run_episode``: one closed-loop episode of perception, policy and skills.

The runner is the only place where the three meet, and every hop is a typed value:
the :class:`~nesy_maniskill.perception.perceiver.Perceiver` returns a ``Percept``, the
policy a ``Decision`` for the percept's belief and the last ``ActionOutcome``, the skills
a :class:`~nesy_maniskill.skills.result.SkillResult` whose outcome goes to the policy,
whose capture (``look_closer``'s wrist view) goes to the perceiver, which fuses it into
the belief, and whose report of the object it moved goes to the episode's
:class:`~nesy_maniskill.perception.tracking.Tracker`, which carries the commanded pose
into every later belief until a view says otherwise. The belief a policy acts on, and
that the skills are handed, is the tracked one, whatever the policy. Envs and perceivers
are built once per worker and kept in its cache.

The simulator's state is read only to score the episode (the env's verdict after every
executed action and at the end), and to store the true state beside the first belief
of each episode (for the report's reliability diagram); the policy never sees either.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from nesy_maniskill.eval.episode import (
    DecisionRecord,
    EpisodeRequest,
    EpisodeResult,
    EpisodeSpec,
    Verdict,
)
from nesy_maniskill.eval.records import save_frame, to_jsonable
from nesy_maniskill.perception.tracking import Tracker
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.symbolic.actions import ActionOutcome

if TYPE_CHECKING:
    from nesy_maniskill.perception import Perceiver, Percept

ORACLE_TRANSLATOR = "oracle"


def perception_of(policy: Any, protocol_translator: str) -> str:
    """The translator an episode of ``policy`` perceives with: the oracle for upper-bound
    policies, a baseline's own (``Policy.translator``), else the protocol's."""
    if policy.needs_oracle_perception:
        return ORACLE_TRANSLATOR
    return policy.translator or protocol_translator


def _world(spec: EpisodeSpec, translator: str, cache: dict, mrf: bool = True) -> tuple[Any, Perceiver]:
    """(env, perceiver) for the spec, built once per worker and reused: the cache holds
    built worlds only (one env, and a perceiver per translator setting and MRF choice on it).
    The protocol's translator settings apply when ``translator`` is the protocol's."""
    from nesy_maniskill.perception import Perceiver, make_translator
    from nesy_maniskill.skills import SkillLibrary
    from nesy_maniskill.tasks.config import make_env

    if cache.get("env_key") != spec.env:
        if "env" in cache:
            cache["env"].close()
        env = make_env(spec.env, obs_mode="none", render_mode="rgb_array", control_mode=SkillLibrary.CONTROL_MODE)
        cache.clear()
        cache.update(env_key=spec.env, env=env, perceivers={})
    settings = spec.translator_settings() if translator == spec.translator else {}
    pkey = (translator, tuple(sorted(settings.items())), mrf)
    if pkey not in cache["perceivers"]:
        cache["perceivers"][pkey] = Perceiver(cache["env"], make_translator(translator, **settings),
                                              refine_with_mrf=mrf)
    return cache["env"], cache["perceivers"][pkey]


def run_episode(request: EpisodeRequest, cache: dict | None = None) -> EpisodeResult:
    """Run one episode; episode-level failures are recorded in the result, not raised."""
    from nesy_maniskill.policies import make_policy

    spec = request.spec
    cache = {} if cache is None else cache
    t_start = time.perf_counter()
    policy = make_policy(spec.policy, **spec.policy_settings())
    translator = perception_of(policy, spec.translator)
    env, perceiver = _world(spec, translator, cache, policy.refine_with_mrf)
    base = env.unwrapped

    def refine(capture):
        """A pick's wrist view before it grasps, fused into perception's current belief
        (``percept`` read at the call: the one the deciding step acts on)."""
        return perceiver.look_closer(percept.belief, capture).belief.estimates

    skills, recorder = _skills(env, spec.robot, request.video_dir, spec.seed, refine)

    env.reset(seed=spec.seed)
    perceiver.reseed(spec.seed)
    percept = perceiver.perceive()
    if request.frame_path is not None:
        noise = percept.added_noise
        save_frame(percept.frame, request.frame_path, percept.evidence.estimates,
                   (0.0, 0.0, 0.0) if noise is None else (noise.rgb_std, noise.depth_std, noise.depth_dropout))
    perception_ms = [percept.ms_total]
    policy.reset(base.object_names, base.goal, spec.seed)

    # The belief a policy acts on and the skills move to: the percept's, with the poses the
    # skills commanded carried in (the percept itself stays perception's own, so a close
    # look fuses into the views alone and the tracker counts each source once).
    tracker, belief = Tracker(), percept.belief
    decisions: list[DecisionRecord] = []
    actions = info_actions = 0
    last: ActionOutcome | None = None
    failure: str | None = "budget"
    success_once = False
    scoring = {"belief": percept.belief, "truth": base.symbolic_state()}  # stored, never shown to the policy
    for _ in range(spec.max_actions):
        success_once = success_once or bool(base.evaluate()["success"][0])  # scoring only
        if policy.reads_frames:  # a policy that acts from pixels sees the sensor frame
            policy.see(percept.frame)
        decision = policy.act(belief, last)
        info = to_jsonable({**decision.info, **scoring, **_mrf_energies(percept)})
        scoring = {}
        if decision.action is None:
            decisions.append(DecisionRecord(None, decision.reason, decision.plan_ms, decision.uncertainty, None, info))
            failure = None
            break
        action = decision.action
        try:
            result = skills.execute(action, belief.estimates)
        except ValueError as e:  # an action the skills cannot even attempt (e.g. unknown object)
            result = SkillResult(ActionOutcome(action, False, failure=f"invalid_action: {e}"))
        actions += 1
        info_actions += action.kind.informative
        tracker = tracker.moved(result.moved)
        if result.capture is not None:  # a wrist view (look_closer's, a missed pick's), for perception only
            percept = perceiver.look_closer(percept.belief, result.capture)
        else:
            percept = perceiver.perceive()
        tracker, belief = tracker.perceived(percept.belief)
        perception_ms.append(percept.ms_total)
        for key in ("grasp_p", "refine"):  # a pick's odds, and its look before the grasp (view, estimates, odds)
            if key in result.outcome.info:
                info[key] = to_jsonable(result.outcome.info[key])
        decisions.append(DecisionRecord(
            str(action), decision.reason, decision.plan_ms, decision.uncertainty,
            "ok" if result.outcome.success else str(result.outcome.failure), info,
        ))
        last = result.outcome

    scored = skills.settle_and_evaluate()  # as the skills benchmark scores
    success = bool(scored["success"][0])
    verdict = Verdict(
        goal_atoms=int(scored["goal_atoms_satisfied"][0]), goal_total=len(base.goal),
        static=bool(scored["objects_static"][0]), hand_empty=not bool(scored["is_grasping"][0]),
        success_once=success_once or success, success_at_end=success,
    )
    if recorder is not None:  # not closed: that would close the worker's cached env
        recorder.flush_video(name=f"{spec.task}-{spec.robot}-{spec.policy}-seed{spec.seed}")
    if success:
        failure = None
    elif failure is None:
        failure = f"policy_stopped: {decisions[-1].reason}" if decisions else "policy_stopped"
    return EpisodeResult(
        spec=spec, success=success, actions=actions, info_actions=info_actions,
        plan_ms=tuple(d.plan_ms for d in decisions), perception_ms=tuple(perception_ms),
        wall_s=time.perf_counter() - t_start, failure=failure, decisions=tuple(decisions), verdict=verdict,
    )


def _skills(env: Any, robot: str, video_dir: Path | None, seed: int, refiner: Any) -> tuple[Any, Any]:
    """A fresh skill library for one episode (skills hold per-episode state: what is in
    the hand; the planner's streams start from the episode's ``seed``), its picks refining
    their estimates with ``refiner``, and the video recorder it steps through when the
    episode is recorded."""
    from nesy_maniskill.skills import SkillConfig, SkillLibrary

    if video_dir is None:
        return SkillLibrary(env, robot=robot, seed=seed, refiner=refiner), None
    # The recorder renders the human camera at every control step, so the skills step
    # through it (they otherwise step the scene directly, unseen by wrappers).
    from mani_skill.utils.wrappers.record import RecordEpisode

    recorder = RecordEpisode(env, output_dir=str(video_dir), save_trajectory=False, save_video=True,
                             save_on_reset=False, video_fps=20)
    return SkillLibrary(recorder, robot=robot, config=SkillConfig(step_through_env=True), seed=seed,
                        refiner=refiner), recorder


def _mrf_energies(percept: Percept) -> dict[str, float]:
    """The MRF energies of the perception the next decision acts on (empty without MRF):
    the theory experiments read them from the stored decisions."""
    report = percept.mrf
    if report is None:
        return {}
    return {"mrf_energy_before": report.energy_before, "mrf_energy_after": report.energy_after}
