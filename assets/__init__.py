"""Packaged data: the MJCF robot model and the scenario files."""

from pathlib import Path

ASSETS_DIR = Path(__file__).resolve().parent


def asset_path(name: str) -> Path:
    """Absolute path of a packaged asset, e.g. ``asset_path("husky.xml")``.

    Raises:
        FileNotFoundError: if no such asset is packaged.
    """
    path = ASSETS_DIR / name
    if not path.exists():
        raise FileNotFoundError(f"no packaged asset named {name!r} in {ASSETS_DIR}")
    return path
