"""Running evaluation and data generation beyond one machine's process pool, on Ray.

Ray is an optional extra (``pip install nesy-maniskill[ray]``): nothing here imports it
at module import time, so the package and its process pool work without it. ``eval``'s
``ray`` backend (:class:`.eval_ray.RayBackend`) registers itself with
:mod:`nesy_maniskill.eval.backends` through the ``nesy_maniskill.backends`` entry point.
See ``docs/scaling.md`` for running on a cluster.
"""
