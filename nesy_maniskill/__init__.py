"""nesy-maniskill: stacking under perceptual uncertainty on ManiSkill3.

Importing the package registers the tasks' gymnasium ids (``NeSySimpleStack-v1``,
``NeSyDeepStack-v1``, ``NeSyClearStack-v1``) without importing ManiSkill, so the command
line starts fast; the first ``gym.make`` of one of them imports :mod:`nesy_maniskill.tasks.stacking`,
which registers the tasks and the ``ur5`` agent with ManiSkill's registries
(see :mod:`nesy_maniskill.registration`).
"""

from nesy_maniskill.registration import register_lazily

register_lazily()

__version__ = "0.1.0"
