"""Every model modfit can simulate or fit, by name."""

from __future__ import annotations

from modfit.errors import ModelSpecError
from modfit.models.agent_models import AGENT_MODELS


def _all_models() -> dict:
    models = dict(AGENT_MODELS)
    try:
        from modfit.models.expert import EXPERT_MODELS
    except ModuleNotFoundError:
        EXPERT_MODELS = {}
    models.update(EXPERT_MODELS)
    return models


def model_names() -> tuple[str, ...]:
    return tuple(_all_models())


def get_model(name: str, kind: str | None = None):
    """The model declared as ``name``; ``kind`` restricts to ``learner`` or ``expert``."""
    models = _all_models()
    if name not in models:
        import difflib

        near = difflib.get_close_matches(name, models, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ModelSpecError(f"unknown model {name!r}{hint}; models: {', '.join(models)}")
    model = models[name]
    if kind is not None and model.kind != kind:
        raise ModelSpecError(f"model {name!r} is an {model.kind} model; expected a {kind} model")
    return model
