"""Locating the MJCF models, in a source checkout (``models/``) and in an installed wheel."""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent
# The wheel carries the top-level models/ folder as vbpsmc_gym/models (see pyproject.toml).
_CANDIDATES = (_HERE / "models", _HERE.parent / "models")


def model_path(name: str = "planar_arm.xml") -> Path:
    """Absolute path of a model file shipped with the package.

    Raises:
        FileNotFoundError: If no copy of the model is found.
    """
    for folder in _CANDIDATES:
        path = folder / name
        if path.is_file():
            return path
    raise FileNotFoundError(f"model {name!r} not found in {[str(c) for c in _CANDIDATES]}")
