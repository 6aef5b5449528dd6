"""Learning code that perception and policies share: checkpoint files and the ResNet-18.

The learned translators (:mod:`nesy_maniskill.perception.learned`, the baselines) and the
learned policies (``sac``, ``end-to-end``) all save weights the same way and two of them
read images through the same backbone. Both live here, below both packages, so neither
imports the other for them: :mod:`.checkpoint` (atomic, size-limited, weights-only
checkpoint files, fp16 weights, loading weights with a message naming what does not fit)
and :mod:`.resnet` (the ResNet-18 trained from scratch). This package imports nothing of
ours but :mod:`nesy_maniskill.errors`.
"""
