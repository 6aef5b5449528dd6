"""The Ray backend's tests reuse the evaluator's scripted episode functions (tests/eval):
results fixed by the spec, so a test knows every row a run must store. The folder goes on
``sys.path``, which a local Ray passes on to its workers (``cluster.runtime_env``)."""

import sys
from pathlib import Path

_EVAL_TESTS = str(Path(__file__).resolve().parents[2] / "eval")
if _EVAL_TESTS not in sys.path:
    sys.path.insert(0, _EVAL_TESTS)
