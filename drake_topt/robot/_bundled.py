"""The robot models bundled with drake_topt (``models/`` in the repository, ``drake_topt/_models``
when installed)."""

from pathlib import Path

__all__ = ["BUNDLED_MODELS", "bundled_model_path", "resolve_model"]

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


def resolve_model(model, base_dir=None) -> Path:
    """The model file that ``model`` names: "bundled name or model file", resolved in one place.

    A file wins over a bundled name of the same spelling; a relative path is taken relative to
    ``base_dir`` (else the working directory).

    Raises:
        ValueError: ``model`` is neither a bundled name nor an existing file (the message lists
            the bundled names).
    """
    if not isinstance(model, (str, Path)) or not str(model).strip():
        raise ValueError(f"robot model must be a bundled name or a model file path, got {model!r}")
    path = Path(model).expanduser()
    if not path.is_absolute() and base_dir:
        path = Path(base_dir) / path
    if path.is_file():
        return path
    if str(model) in BUNDLED_MODELS:
        return bundled_model_path(str(model))
    raise ValueError(f"robot model {str(model)!r} is neither a bundled model "
                     f"{sorted(BUNDLED_MODELS)} nor an existing model file ({path})")
