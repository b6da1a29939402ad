"""The robot models bundled with drake_topt (``models/`` in the repository, ``drake_topt/_models``
when installed)."""

from pathlib import Path

__all__ = ["BUNDLED_MODELS", "bundled_model_path"]

#: Bundled robot models: name -> URDF path relative to the models directory.
BUNDLED_MODELS = {"m16ib": "m16ib/m16ib.urdf", "puma560": "puma560/puma560.urdf"}


def _models_dir() -> Path:
    package = Path(__file__).resolve().parents[1]  # drake_topt/
    for candidate in (package.parent / "models", package / "_models"):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"the bundled models directory was not found next to {package}")


def bundled_model_path(name: str) -> Path:
    """Path of a bundled model's URDF (``"m16ib"`` or ``"puma560"``)."""
    if name not in BUNDLED_MODELS:
        raise ValueError(f"unknown bundled robot {name!r}; choose one of {sorted(BUNDLED_MODELS)}")
    return _models_dir() / BUNDLED_MODELS[name]
