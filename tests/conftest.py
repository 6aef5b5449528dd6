"""Shared test set-up: ManiSkill must find the offline YCB set before it is imported.

``MS_ASSET_DIR`` is read by ``mani_skill`` when it is first imported, so it is set here,
before any test module imports it. The YCB models are optional (primitive stand-ins
replace them): tests marked ``@pytest.mark.ycb`` skip, with the reason, where ManiSkill
does not find them, and build nothing.
"""

import os
from pathlib import Path

import pytest

_shared = Path(__file__).resolve().parents[1].parent / "shared" / "maniskill_assets"
if "MS_ASSET_DIR" not in os.environ and _shared.is_dir():
    os.environ["MS_ASSET_DIR"] = str(_shared)
os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")

YCB_SKIP_REASON = "YCB models not installed"
"""Start of every skip reason of a ``ycb`` test (``.ci/run`` checks for it)."""


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    """Skip ``ycb`` tests before their fixtures build an env, where the models are missing."""
    if item.get_closest_marker("ycb") is None:
        return
    from nesy_maniskill.tasks.objects import ycb_available, ycb_dir

    if not ycb_available():
        pytest.skip(f"{YCB_SKIP_REASON} under {ycb_dir()} (set MS_ASSET_DIR or run "
                    "`python -m mani_skill.utils.download_asset ycb`)")
