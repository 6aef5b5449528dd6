"""Online POMDP baselines: POMCP and AR-DESPOT over a stacking POMDP.

:mod:`.framework` holds the problem-independent parts (models, particle belief,
agent), :mod:`.pomcp` and :mod:`.despot` the solvers, :mod:`.stacking_world` the stacking
POMDP's world and beliefs from perception, :mod:`.stacking_models` its models for one
decision, :mod:`.policy` the project policies ``pomcp``
and ``despot``, and :mod:`.bench` their speed benchmark.
"""

from nesy_maniskill.policies.pomdp.despot import DESPOT
from nesy_maniskill.policies.pomdp.framework import (
    POMDP,
    Agent,
    ObservationModel,
    ParticleBelief,
    PolicyModel,
    RewardModel,
    TransitionModel,
)
from nesy_maniskill.policies.pomdp.policy import (
    DESPOTConfig,
    DESPOTPolicy,
    POMCPConfig,
    POMCPPolicy,
    SearchConfig,
)
from nesy_maniskill.policies.pomdp.pomcp import POMCP
from nesy_maniskill.policies.pomdp.stacking_world import (
    StackingModelConfig,
    StackingWorld,
    on_confusion_rates,
)

__all__ = [
    "DESPOT",
    "POMCP",
    "POMDP",
    "Agent",
    "DESPOTConfig",
    "DESPOTPolicy",
    "ObservationModel",
    "POMCPConfig",
    "POMCPPolicy",
    "ParticleBelief",
    "PolicyModel",
    "RewardModel",
    "SearchConfig",
    "StackingModelConfig",
    "StackingWorld",
    "TransitionModel",
    "on_confusion_rates",
]
