"""The ``end-to-end`` policy on hand-made sensor frames (no simulator), the Policy
interface's frame hook, the shipped checkpoint, and one smoke episode through the runner."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nesy_maniskill.eval.episode import EpisodeRequest, EpisodeSpec
from nesy_maniskill.eval.runner import run_episode
from nesy_maniskill.learning.checkpoint import MAX_BYTES
from nesy_maniskill.perception.base import PerceptionFrame
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.policies import load_policy_config, make_policy, policy_class
from nesy_maniskill.policies.end_to_end.model import E2EConfig, E2ENet
from nesy_maniskill.policies.end_to_end.policy import DEFAULT_CHECKPOINT, EndToEndPolicy
from nesy_maniskill.policies.end_to_end.training import load_e2e_checkpoint, save_e2e_checkpoint
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import On
from nesy_maniskill.tasks.capture import RobotBody
from nesy_maniskill.tasks.config import EnvConfig
from nesy_maniskill.tasks.objects import SPECS

NAMES = ("o0", "o1", "o2")
MODELS = ("004_sugar_box", "061_foam_brick", "077_rubiks_cube")
GOAL = (On("o1", "o0"),)


def frame_of(seed: int, camera: str = "base_camera", size: int = 96) -> SensorFrame:
    """A hand-made sensor frame: a grey table with three coloured blocks."""
    rng = np.random.default_rng(seed)
    rgb = np.full((size, size, 3), 120, dtype=np.uint8)
    for k in range(3):
        y, x = rng.integers(10, size - 30, 2)
        rgb[y:y + 20, x:x + 20] = (np.asarray(SPECS[MODELS[k]].color) * 255).astype(np.uint8)
    f = size / 2 / np.tan(np.deg2rad(31))
    return SensorFrame(
        rgb=rgb, depth=np.full((size, size), 0.6, np.float32),
        intrinsics=np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1.0]]), cam2world=np.eye(4),
        object_names=NAMES, catalogue=tuple(SPECS[m] for m in MODELS),
        robot=RobotBody(np.zeros(9), np.array([[3.0, 3.0, 3.0]]), 0.008), camera=camera,
    )


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> str:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("e2e") / "random.pt"
    save_e2e_checkpoint(path, E2ENet(E2EConfig(image_size=64, embed=32, hidden=32, id_dim=8)), {})
    return str(path)


def test_the_policy_reads_frames_and_its_own_sensor_only_translator():
    cls = policy_class("end-to-end")
    assert cls is EndToEndPolicy and cls.reads_frames and cls.translator == "rgbd"
    assert not cls.needs_oracle_perception and not cls.refine_with_mrf
    assert not policy_class("nesy").reads_frames  # the hook is opt-in
    with pytest.raises(NotImplementedError, match="does not read frames"):
        make_policy("symbolic-threshold").see(frame_of(0))
    assert load_policy_config("policies/end-to-end.yaml") == {"checkpoint": None}
    assert make_policy("end-to-end").model is None  # building reads no file; the first reset does
    with pytest.raises(FileNotFoundError, match="no end-to-end checkpoint"):
        make_policy("end-to-end", checkpoint="/nonexistent/e2e.pt").reset(NAMES, GOAL, 0)


def test_it_acts_on_hand_made_frames_naming_the_episodes_objects(checkpoint):
    policy = make_policy("end-to-end", checkpoint=checkpoint)
    policy.reset(NAMES, GOAL, 0)
    last = None
    for t in range(4):
        policy.see(frame_of(t))
        decision = policy.act(None, last)  # the belief is not read
        assert decision.reason.startswith("network: ")
        assert len(decision.info["p_kind"]) == 3 and abs(sum(decision.info["p_kind"]) - 1) < 1e-5
        action = decision.action
        if action is None:
            break
        assert action.kind in (ActionKind.PICK, ActionKind.PLACE) and action.args[0] in NAMES
        if action.kind is ActionKind.PLACE:
            assert action.args[1] in (*NAMES, TABLE) and action.args[1] != action.args[0]
        last = ActionOutcome(action, True)


def test_the_history_changes_the_next_decision(checkpoint):
    """The LSTM carries the episode: the same frame after different histories gives different outputs."""
    a, b = make_policy("end-to-end", checkpoint=checkpoint), make_policy("end-to-end", checkpoint=checkpoint)
    for p in (a, b):
        p.reset(NAMES, GOAL, 0)
    a.see(frame_of(0))
    a.act(None, None)
    a.see(frame_of(1))
    pa = a.act(None, ActionOutcome(SymbolicAction(ActionKind.PICK, ("o1",)), True)).info["p_kind"]
    b.see(frame_of(1))
    pb = b.act(None, None).info["p_kind"]
    assert not np.allclose(pa, pb)


def test_it_refuses_to_act_blind_or_on_privileged_frames(checkpoint):
    policy = make_policy("end-to-end", checkpoint=checkpoint)
    with pytest.raises(ValueError, match="call reset before see"):
        policy.see(frame_of(0))
    policy.reset(NAMES, GOAL, 0)
    with pytest.raises(ValueError, match="call see"):
        policy.act(None, None)
    privileged = PerceptionFrame(rgb=np.zeros((8, 8, 3), np.uint8), depth=np.zeros((8, 8), np.float32),
                                 segmentation=np.zeros((8, 8), np.int32), intrinsics=np.eye(3),
                                 cam2world=np.eye(4), object_names=NAMES, seg_ids=(1, 2, 3))
    with pytest.raises(TypeError, match="sensor frames only"):
        policy.see(privileged)
    with pytest.raises(ValueError, match="'hand_camera' frame"):
        policy.see(frame_of(0, camera="hand_camera"))
    policy.see(frame_of(0))
    policy.act(None, None)
    with pytest.raises(ValueError, match="call see"):  # one frame per decision
        policy.act(None, None)


def test_the_shipped_checkpoint_loads_within_the_size_limit():
    assert DEFAULT_CHECKPOINT.stat().st_size <= MAX_BYTES
    raw = torch.load(DEFAULT_CHECKPOINT, weights_only=True)
    assert raw["format"] == "nesy-maniskill-end-to-end"
    model, meta = load_e2e_checkpoint(DEFAULT_CHECKPOINT)
    assert meta["train_episodes"] > 0 and meta["history"] and set(meta["val"]) >= {"kind", "object", "target"}
    assert model.config.image_size == meta["demo_config"]["image_size"]


@pytest.mark.slow
@pytest.mark.ycb
def test_a_smoke_episode_runs_end_to_end_through_the_runner():
    world = EnvConfig("simple_stack", object_set="ycb", sensor="noisy", domain_randomization=True)
    spec = EpisodeSpec(task="simple_stack", env=world, policy="end-to-end", seed=3, translator="geometric",
                       max_actions=3)
    cache: dict = {}
    result = run_episode(EpisodeRequest(spec), cache)
    assert result.failure is None or not result.failure.startswith("error"), result.failure
    assert result.decisions and all(d.reason.startswith("network: ") for d in result.decisions)
    assert result.actions >= 1 and result.verdict is not None and result.verdict.goal_total >= 1
    (perceiver,) = cache["perceivers"].values()
    assert perceiver.translator.name == "rgbd" and not perceiver.translator.privileged  # whatever the protocol said
    assert not perceiver.refine_with_mrf
