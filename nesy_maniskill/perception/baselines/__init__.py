"""The paper's neural-symbolic baselines on the sensor-only detector (issue 17).

``ltn`` (Logic Tensor Networks, :mod:`.ltn_model`) and ``predinet`` (PrediNet,
:mod:`.predinet`) learn the five relations over the ``rgbd`` detector's objects
(:mod:`.features`); ``ns-vqa`` (:mod:`.nsvqa`) is the NS-VQA pipeline on the sensor-only
learned network. See ``docs/baselines.md``.
"""
