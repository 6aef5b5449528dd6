"""Shared test set-up: ManiSkill must find the offline YCB set before it is imported."""

import os
from pathlib import Path

_shared = Path(__file__).resolve().parents[1].parent / "shared" / "maniskill_assets"
if "MS_ASSET_DIR" not in os.environ and _shared.is_dir():
    os.environ["MS_ASSET_DIR"] = str(_shared)
os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
