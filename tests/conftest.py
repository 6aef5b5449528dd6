"""Shared test set-up: ManiSkill must find the offline YCB set before it is imported.

``MS_ASSET_DIR`` is read by ``mani_skill`` when it is first imported, so it is set here,
before any test module imports it. The YCB models are optional (primitive stand-ins
replace them): tests marked ``@pytest.mark.ycb`` skip, with the reason, where ManiSkill
does not find them, and build nothing. Plug-in tests install real distributions
(:func:`install_dist`).
"""

import importlib
import os
import sys
import textwrap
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
    from nesy_maniskill.tasks.assets import ycb_available, ycb_dir

    if not ycb_available():
        pytest.skip(f"{YCB_SKIP_REASON} under {ycb_dir()} (set MS_ASSET_DIR or run "
                    "`python -m mani_skill.utils.download_asset ycb`)")


@pytest.fixture
def install_dist(tmp_path, monkeypatch):
    """Install a real distribution where ``importlib.metadata`` (and spawned workers) find it.

    ``install_dist(name, files, entry_points)`` writes ``files`` (relative path -> source)
    and ``<name>-0.1.dist-info/{METADATA, entry_points.txt}`` into a fresh folder put on
    ``sys.path`` and ``PYTHONPATH``; ``entry_points`` maps group -> {entry name: value}.
    The packages it imported are forgotten afterwards, so each test imports its own.
    """
    packages: set[str] = set()  # top-level modules the installed files define

    def install(name: str, files: dict[str, str], entry_points: dict[str, dict[str, str]]) -> Path:
        root = tmp_path / f"site-{name}"
        for rel, source in files.items():
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_text(textwrap.dedent(source))
        info = root / f"{name}-0.1.dist-info"
        info.mkdir(parents=True)
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
        (info / "entry_points.txt").write_text("".join(
            f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in eps.items()) + "\n"
            for group, eps in entry_points.items()
        ))
        monkeypatch.syspath_prepend(str(root))
        monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(root), *filter(None, [os.environ.get("PYTHONPATH")])]))
        importlib.invalidate_caches()
        packages.update(Path(rel).parts[0].removesuffix(".py") for rel in files)
        return root

    yield install
    for mod in [m for m in sys.modules if m.split(".")[0] in packages]:
        del sys.modules[mod]
