"""``run_episode``: one closed-loop episode of perception, policy and skills.

The runner is the only place where the three meet. It builds (and caches, per worker)
the env, the perception wrapper and the skill library, then loops: the policy sees the
newest belief and the last outcome, returns an action, the skills execute it on the
belief's object estimates, and perception looks again (a ``look_closer`` fuses the
wrist view it brought back into the belief). The simulator's state is read only to
score the episode at the end, and to store the true state beside the first belief of
each episode (for the report's reliability diagram; the policy never sees it).
"""

from __future__ import annotations

import time
from typing import Any

from nesy_maniskill.eval.episode import DecisionRecord, EpisodeResult, EpisodeSpec, with_verdict
from nesy_maniskill.eval.pool import FRAME_PATH_KEY, VIDEO_DIR_KEY
from nesy_maniskill.eval.records import save_frame, to_jsonable
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.symbolic.actions import ActionOutcome

ORACLE_TRANSLATOR = "oracle"


def _env_key(spec: EpisodeSpec) -> tuple:
    return (spec.registered_task, spec.robot, spec.object_set, spec.num_objects, spec.goal_template)


def _world(spec: EpisodeSpec, translator: str, cache: dict) -> tuple[Any, Any, Any]:
    """(env, perception wrapper, skills) for the spec, built once per worker and reused."""
    import gymnasium as gym

    import nesy_maniskill  # noqa: F401  (registers envs and robots)
    from nesy_maniskill.perception import SymbolicPerceptionWrapper, make_translator
    from nesy_maniskill.skills import SkillLibrary
    from nesy_maniskill.tasks import env_id

    key = _env_key(spec)
    if cache.get("env_key") != key:
        if "env" in cache:
            cache["env"].close()
        num = spec.num_objects if not isinstance(spec.num_objects, list) else tuple(spec.num_objects)
        env = gym.make(
            env_id(spec.registered_task), robot_uids=spec.robot, obs_mode="none", render_mode="rgb_array",
            control_mode=SkillLibrary.CONTROL_MODE,
            object_set=spec.object_set, num_objects=num, goal_template=spec.goal_template,
        )
        cache.clear()
        cache.update(env_key=key, env=env, wrappers={})
    settings = spec.translator_settings() if translator == spec.translator else {}
    wkey = (translator, tuple(sorted(settings.items())))
    if wkey not in cache["wrappers"]:
        cache["wrappers"][wkey] = SymbolicPerceptionWrapper(cache["env"], translator=make_translator(translator, **settings))
    # Skills hold per-episode state (what is in the hand): a fresh library per episode.
    return cache["env"], cache["wrappers"][wkey], SkillLibrary(cache["env"], robot=spec.robot)


def run_episode(spec: EpisodeSpec, cache: dict | None = None) -> EpisodeResult:
    """Run one episode; episode-level failures are recorded in the result, not raised."""
    from nesy_maniskill.policies import make_policy

    cache = {} if cache is None else cache
    t_start = time.perf_counter()
    video_dir = cache.pop(VIDEO_DIR_KEY, None)  # asked for by the pool for this episode only
    frame_path = cache.pop(FRAME_PATH_KEY, None)
    policy = make_policy(spec.policy, **spec.policy_settings())
    translator = ORACLE_TRANSLATOR if policy.needs_oracle_perception else spec.translator
    env, perception, skills = _world(spec, translator, cache)
    base = env.unwrapped
    recorder = None
    if video_dir is not None:
        # The recorder renders the human camera at every control step, so the skills step
        # through it (they otherwise step the scene directly, unseen by wrappers).
        from mani_skill.utils.wrappers.record import RecordEpisode

        from nesy_maniskill.skills import SkillConfig, SkillLibrary

        recorder = RecordEpisode(env, output_dir=video_dir, save_trajectory=False, save_video=True,
                                 save_on_reset=False, video_fps=20)
        skills = SkillLibrary(recorder, robot=spec.robot, config=SkillConfig(step_through_env=True))

    obs, _ = perception.reset(seed=spec.seed)
    belief = obs["symbolic"]
    if frame_path is not None:
        save_frame(perception.last_frame, frame_path)
    perception_ms = [_perception_ms(perception)]
    mrf = _mrf_report(perception)
    policy.reset(base.object_names, base.goal)

    decisions: list[DecisionRecord] = []
    actions = info_actions = 0
    last: ActionOutcome | None = None
    failure: str | None = "budget"
    scoring = {"belief": belief, "truth": base.symbolic_state()}  # stored, never shown to the policy
    for _ in range(spec.max_actions):
        decision = policy.act(belief, last)
        info = to_jsonable({**decision.info, **scoring, **mrf})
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
        outcome = result.outcome
        actions += 1
        info_actions += action.kind.informative
        if result.capture is not None:  # look_closer's wrist view
            belief = perception.look_closer(capture=result.capture)
        else:
            belief = perception.perceive()
        perception_ms.append(_perception_ms(perception))
        mrf = _mrf_report(perception)
        decisions.append(DecisionRecord(
            str(action), decision.reason, decision.plan_ms, decision.uncertainty,
            "ok" if outcome.success else str(outcome.failure), info,
        ))
        last = outcome

    scored = skills.settle_and_evaluate()  # as the skills benchmark scores
    success = bool(scored["success"][0])
    if recorder is not None:  # not closed: that would close the worker's cached env
        recorder.flush_video(name=f"{spec.task}-{spec.robot}-{spec.policy}-seed{spec.seed}")
    if success:
        failure = None
    else:
        if failure is None:
            failure = f"policy_stopped: {decisions[-1].reason}" if decisions else "policy_stopped"
        failure = with_verdict(failure, int(scored["goal_atoms_satisfied"][0]), len(base.goal),
                               bool(scored["objects_static"][0]), bool(scored["is_grasping"][0]))
    return EpisodeResult(
        spec=spec, success=success, actions=actions, info_actions=info_actions,
        plan_ms=tuple(d.plan_ms for d in decisions), perception_ms=tuple(perception_ms),
        wall_s=time.perf_counter() - t_start, failure=failure, decisions=tuple(decisions),
    )


def _mrf_report(perception) -> dict[str, float]:
    """The MRF energies of the perception the next decision acts on (empty without MRF):
    the theory experiments read them from the stored decisions."""
    report = perception.last_perception.mrf
    if report is None:
        return {}
    return {"mrf_energy_before": report.energy_before, "mrf_energy_after": report.energy_after}


def _perception_ms(perception) -> float:
    p = perception.last_perception
    return p.ms_capture + p.ms_translate + p.ms_mrf
