"""The ``end-to-end`` policy: the paper's neural end-to-end baseline, acting from pixels.

"ResNet + LSTM imitation" in the seed paper's YCB table: a network that maps the
history of scene images to the next skill call, with no symbolic state and no planner.
Ours (:mod:`.model`, trained by :mod:`.training` on :mod:`.demos`) sees, at every
decision, the percept's :class:`~nesy_maniskill.perception.sensing.SensorFrame` (the
runner hands it over through :meth:`Policy.see`, because the policy declares
:attr:`reads_frames`), the outcome of its previous call, the goal and the episode's
catalogue, and names the next call: pick x, place x on y or on the table, or stop.

The belief is not an input: the network never sees it. The skills still need object
positions to move the arm; those come from the belief's estimates, which the runner
passes to the skills, and the belief comes from the sensor-only ``rgbd`` translator
(:attr:`translator`), so even the estimates are perception, not simulator state,
whatever translator the protocol names. No MRF: nothing here reads the belief's atoms.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.policies.base import Decision, Policy
from nesy_maniskill.policies.end_to_end.demos import (
    KINDS,
    MODEL_IDS,
    NONE,
    action_of,
    goal_codes,
    image_input,
    outcome_codes,
)
from nesy_maniskill.policies.registry import register_policy
from nesy_maniskill.symbolic.actions import ActionOutcome
from nesy_maniskill.symbolic.atoms import GroundAtom, ProbabilisticSymbolicState
from nesy_maniskill.tasks.capture import SCENE_CAMERA

if TYPE_CHECKING:
    from nesy_maniskill.policies.end_to_end.model import E2ENet

DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[2] / "assets" / "checkpoints" / "end_to_end.pt"


@lru_cache(maxsize=2)
def _load(path: str) -> tuple[E2ENet, dict[str, Any]]:
    """One loaded network per file and process (the runner makes a policy per episode)."""
    from nesy_maniskill.policies.end_to_end.training import load_e2e_checkpoint

    return load_e2e_checkpoint(path)


@dataclass(frozen=True)
class EndToEndConfig:
    """``checkpoint``: a file of ``train --model end-to-end``; None: the shipped one."""

    checkpoint: str | None = None


@register_policy("end-to-end")
class EndToEndPolicy(Policy):
    """ResNet-18 + LSTM imitation of the scripted oracle (see module docstring)."""

    reads_frames = True
    translator: ClassVar[str | None] = "rgbd"
    refine_with_mrf: ClassVar[bool] = False

    def __init__(self, config: EndToEndConfig | None = None, **settings: Any) -> None:
        self.config = replace(config or EndToEndConfig(), **settings)
        self.checkpoint = str(DEFAULT_CHECKPOINT if self.config.checkpoint is None else self.config.checkpoint)
        self.model: E2ENet | None = None  # loaded at the first reset (building a policy reads no file)
        self.metadata: dict[str, Any] = {}
        self._objects: tuple[str, ...] = ()
        self._goal: tuple[GroundAtom, ...] = ()
        self._ids: dict[str, int] = {}
        self._image: np.ndarray | None = None
        self._state: Any = None

    def reset(self, objects: tuple[str, ...], goal: tuple[GroundAtom, ...], seed: int) -> None:
        if self.model is None:
            self.model, self.metadata = _load(self.checkpoint)
        self._objects, self._goal = tuple(objects), tuple(goal)
        self._ids, self._image, self._state = {}, None, None

    def see(self, frame: SensorFrame) -> None:
        """Take the scene camera's sensor frame the next decision acts on (sensor data
        only: a privileged frame is refused). The first frame names the episode's
        objects by catalogue identity."""
        if self.model is None:
            raise ValueError("end-to-end: call reset before see")
        if not isinstance(frame, SensorFrame):
            raise TypeError(f"end-to-end reads sensor frames only, got {type(frame).__name__}")
        if frame.camera != SCENE_CAMERA:
            raise ValueError(f"end-to-end reads the {SCENE_CAMERA!r} camera, got a {frame.camera!r} frame")
        if frame.object_names != self._objects:
            raise ValueError(f"frame objects {frame.object_names} are not the episode's {self._objects}")
        self._ids = {n: MODEL_IDS.index(s.model_id) for n, s in zip(frame.object_names, frame.catalogue, strict=True)}
        self._image = image_input(frame.rgb, self.model.config.image_size)

    def act(self, belief: ProbabilisticSymbolicState, last: ActionOutcome | None = None) -> Decision:
        """The network's next call for the frame :meth:`see` took (the belief is not read)."""
        import torch

        from nesy_maniskill.policies.end_to_end.model import Steps

        if self._image is None or self.model is None:
            raise ValueError("end-to-end acts from pixels: reset, then call see(frame) before every act")
        models = np.full((1, len(self._objects)), NONE, dtype=np.int64)
        models[0] = [self._ids[n] for n in self._objects]
        steps = Steps(
            images=torch.from_numpy(np.ascontiguousarray(self._image.transpose(2, 0, 1)))[None, None],
            previous=torch.tensor([[outcome_codes(last, self._ids)]], dtype=torch.int64),
            goal=torch.from_numpy(goal_codes(self._goal, self._ids).astype(np.int64))[None],
            models=torch.from_numpy(models), valid=torch.ones(1, 1, dtype=torch.bool),
        )
        with torch.no_grad():
            out, self._state = self.model(steps, self._state)
            kind = int(out["kind"][0, 0].argmax())
            obj = int(out["object"][0, 0].argmax()) if KINDS[kind] != "stop" else NONE
            target = NONE
            if KINDS[kind] == "place":
                logits = self.model.target_logits(out["h"], torch.tensor([[obj]]), out["mask"])
                target = int(logits[0, 0].argmax())
            p_kind = torch.softmax(out["kind"][0, 0], -1)
        self._image = None  # a new frame for every decision
        action = action_of((kind, obj, target), self._objects, models[0])
        return Decision(action, f"network: {KINDS[kind]} (p={float(p_kind[kind]):.2f})",
                        info={"p_kind": [float(p) for p in p_kind]})
