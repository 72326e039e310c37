"""Every model modfit can simulate or fit, by name."""

from __future__ import annotations

from modfit.common import did_you_mean
from modfit.errors import ModelSpecError
from modfit.protocol import Model


def _all_models() -> dict[str, Model]:
    from modfit.models.agent_models import AGENT_MODELS
    from modfit.models.bandit_variants import BANDIT_VARIANTS
    from modfit.models.expert import EXPERT_MODELS
    from modfit.models.walker import WALKER_MODELS

    models: dict[str, Model] = dict(AGENT_MODELS)
    models.update(BANDIT_VARIANTS)
    models.update(EXPERT_MODELS)
    models.update(WALKER_MODELS)
    return models


def model_names() -> tuple[str, ...]:
    """The names of every registered model, learners first, then those installed packages
    declare (entry-point group ``modfit.models``)."""
    from modfit.models.user import entry_point_models

    built_in = tuple(_all_models())
    return built_in + tuple(n for n in entry_point_models() if n not in built_in)


def get_model(name: str, kind: str | None = None) -> Model:
    """The model declared as ``name``; ``kind`` restricts to ``learner`` or ``expert``.

    ``name`` may also be ``package.module:NAME`` (a user's model, see
    :mod:`modfit.models.user`) or a name an installed package declares in the
    entry-point group ``modfit.models``.

    Raises
    ------
    ModelSpecError
        An unknown name (with the closest one and the list), or a model of
        another kind than ``kind``.
    """
    models = _all_models()
    if name not in models and ":" in name:
        from modfit.models.user import load_model

        return _of_kind(load_model(name), name, kind)
    if name not in models:
        from modfit.models.user import entry_point_models, load_model

        declared = entry_point_models()
        if name in declared:
            return _of_kind(load_model(declared[name]), name, kind)
        raise ModelSpecError(
            f"unknown model {name!r}{did_you_mean(name, models)}; models: {', '.join(models)}"
        )
    return _of_kind(models[name], name, kind)


def _of_kind(model: Model, name: str, kind: str | None) -> Model:
    if kind is not None and model.kind != kind:
        raise ModelSpecError(f"model {name!r} is an {model.kind} model; expected a {kind} model")
    return model
