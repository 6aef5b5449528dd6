"""``sac``: discrete Soft Actor-Critic on the flattened belief, trained on the stacking POMDP.

:mod:`.features` (observation and action table), :mod:`.model_env` (the vectorised
generative model with its belief simulator), :mod:`.networks`, :mod:`.loss` (the discrete
SAC losses), :mod:`.training` (replay, updates, curve, checkpoint) and :mod:`.policy`
(the deployed ``sac`` policy). Only :mod:`.policy` is imported here (it registers ``sac``
and loads torch when a policy is built); the rest loads torch or scipy when used.
"""

from nesy_maniskill.policies.sac.policy import SACPolicy, SACPolicyConfig

__all__ = ["SACPolicy", "SACPolicyConfig"]
