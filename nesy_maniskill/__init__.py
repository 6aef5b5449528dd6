"""nesy-maniskill: stacking under perceptual uncertainty on ManiSkill3.

Importing the package registers the tasks (``NeSySimpleStack-v1``, ``NeSyDeepStack-v1``,
``NeSyClearStack-v1``) and the ``ur5`` agent with ManiSkill's registries.
"""

import nesy_maniskill.tasks  # noqa: F401  (registers the envs)
import nesy_maniskill.tasks.robots  # noqa: F401  (registers the ur5 agent)

__version__ = "0.1.0"
