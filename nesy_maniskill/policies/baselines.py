"""The paper's neural-symbolic baselines as policies: ``ltn``, ``predinet``, ``ns-vqa``.

Each compares a way of turning images into symbols, so its perception is part of the
policy: the class names its translator (:attr:`Policy.translator`, honoured by the
runner whatever the protocol's translator is) and plans like ``symbolic-threshold``:
one thresholded state (0.5), planned once and executed open loop, replanning only when
the plan runs out or an action fails; no information actions, no MRF refinement
(:attr:`Policy.refine_with_mrf`), no belief memory. The translators are
:mod:`nesy_maniskill.perception.baselines`; a protocol lists the policies with
``policies/<name>.yaml``.
"""

from __future__ import annotations

from nesy_maniskill.policies.nesy import ThresholdPolicy
from nesy_maniskill.policies.registry import register_policy


class BaselinePolicy(ThresholdPolicy):
    """``symbolic-threshold`` on a baseline's own translator, without the MRF."""

    refine_with_mrf = False


@register_policy("ltn")
class LTNPolicy(BaselinePolicy):
    """Logic Tensor Networks' thresholded state (Badreddine et al., 2022)."""

    translator = "ltn"


@register_policy("predinet")
class PrediNetPolicy(BaselinePolicy):
    """PrediNet's thresholded state (Shanahan et al., 2020)."""

    translator = "predinet"


@register_policy("ns-vqa")
class NSVQAPolicy(BaselinePolicy):
    """The NS-VQA pipeline's state (Yi et al., 2018)."""

    translator = "ns-vqa"
