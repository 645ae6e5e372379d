r"""The one registry of tyre models, and `get_model` / `build` that read it.

`MODELS` maps a model's name to a function of no arguments that makes it (an
[`AbstractTyreModel`][jaxtyre.model.AbstractTyreModel]). The rigid ring's variants are data:
RRT10, RRT8 and RRT7 are one `RigidRingModel` with three `Couplings`. A new model is a package
under `models/` and one `register` call (here for the built-in ones; anywhere for a model of
your own, before the first `build`): nothing else in jaxtyre names a model.
"""

from __future__ import annotations

from typing import Callable

from ..model import AbstractTyreModel, Built
from .flexring.model import FlexRingModel
from .rigid_ring.equations import MODELS as COUPLINGS
from .rigid_ring.model import RigidRingModel

__all__ = ["MODELS", "MODEL_NAMES", "DEFAULT_MODEL", "register", "model_names", "get_model", "build"]

#: The models by name: name -> a function of no arguments returning the model.
MODELS: dict[str, Callable[[], AbstractTyreModel]] = {}


def register(name: str, make: Callable[[], AbstractTyreModel]) -> None:
    """Register a model under `name` (`make()` returns it); a name is registered once."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"model name {name!r} must be a non-empty string")
    if name in MODELS:
        raise ValueError(f"model = {name!r} is registered already")
    MODELS[name] = make


for _name, _c in COUPLINGS.items():
    register(_name, lambda c=_c: RigidRingModel(c))
register("flexring", FlexRingModel)

#: The built-in models' names, in the registry's order (`model_names()` adds any registered later).
MODEL_NAMES = tuple(MODELS)
#: The command line's and `Scenario`'s default model.
DEFAULT_MODEL = "rrt10"


def model_names() -> tuple[str, ...]:
    """Every registered model's name, in the order of registration."""
    return tuple(MODELS)


def get_model(name: str) -> AbstractTyreModel:
    """The model registered under `name` (ValueError naming it otherwise)."""
    if name not in MODELS:
        raise ValueError(f"model = {name!r} is unknown: choose one of {', '.join(MODELS)}")
    return MODELS[name]()


def build(scn) -> Built:
    """Validate a `Scenario` and build it with its model (see `Scenario`)."""
    return get_model(scn.model).build(scn)
