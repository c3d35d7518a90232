# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One way to build the budget pipeline: parameters, engine and router.

The node, the offline replay, the live replay and tune all build what they
run here, so the same parameters give the same engine everywhere. Errors are
the core's :class:`~navprop_ros.core.errors.ConfigError` (naming the file or
key); the tools turn them into their exit status, the node into a refused
parameter.
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.config import ModelFactory
from navprop_ros.pipeline.params import defaults, engine_config, load_params_file, validate
from navprop_ros.pipeline.routing import InputRouter

__all__ = ['Pipeline', 'load_parameters', 'build_pipeline']


@dataclass(frozen=True, kw_only=True)
class Pipeline:
    """What turns input messages into snapshots.

    Attributes
    ----------
    params : dict
        The validated parameters it was built from.
    engine : BudgetEngine
        The engine.
    router : InputRouter
        The router feeding it.
    """

    params: dict[str, Any]
    engine: BudgetEngine
    router: InputRouter


def load_parameters(path: Path | None = None) -> dict[str, Any]:
    """Return validated parameters from a ``ros__parameters`` file, or the defaults.

    Raises
    ------
    ConfigError
        A bad file or value (the message names it).
    """
    if path is None:
        return validate(defaults())
    return load_params_file(Path(path))


def build_pipeline(params: dict[str, Any], *,
                   model_factory: ModelFactory | None = None) -> Pipeline:
    """Build the engine and its router from validated parameters.

    Parameters
    ----------
    params : dict
        Validated parameters (:func:`load_parameters`,
        :func:`navprop_ros.pipeline.params.validate`); ``model: full`` included.
    model_factory : callable, optional
        ``factory(kin) -> ErrorModel`` instead of the parameters' model
        (tune records the sensitivities this way).

    Raises
    ------
    ConfigError
        Parameters the engine cannot use.
    """
    engine = BudgetEngine(engine_config(params, model_factory=model_factory))
    return Pipeline(params=params, engine=engine, router=InputRouter(engine, params))
