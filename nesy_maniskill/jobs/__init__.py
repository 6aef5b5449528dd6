"""The application layer: what runs things, above the domain packages.

The command line (:mod:`.cli`) and one module per sub-command (``eval``, ``report``,
``theory``, ``demo``, ``generate-data`` with its ``--demos`` recorder, ``train`` with its
table of trainers, ``train-rgbd``, the offline ``train_identity``), the benchmarks
(:mod:`.bench`) and the Ray backend (:mod:`.ray`). The domain packages (``symbolic``,
``tasks``, ``planning``, ``perception``, ``skills``, ``policies``, ``eval``) never import
this package (an import-linter contract in ``pyproject.toml`` checks it); what a
command calls (``eval.evaluate.evaluate``, the training loops) stays there.
"""
