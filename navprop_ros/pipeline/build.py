# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One way to build the budget pipeline: parameters, engine and router.

The node, the offline replay, the live replay and tune all build what they
run here, so the same parameters give the same engine everywhere.
:func:`build_pipeline` raises the core's
:class:`~navprop_ros.core.errors.ConfigError` (naming the file or key), which
the node turns into a refused parameter. The tools load and build with
:func:`load_params` and :func:`tool_pipeline`, the one place where a
``ConfigError`` becomes a :class:`~navprop_ros.errors.ParamsError` (exit
status 2).
"""

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.config import ModelFactory
from navprop_ros.core.errors import ConfigError
from navprop_ros.errors import ParamsError
from navprop_ros.pipeline.params import (defaults, engine_config, load_params_file, NODE_NAME,
                                         read_params_file, validate)
from navprop_ros.pipeline.routing import InputRouter

__all__ = ['Pipeline', 'build_pipeline', 'load_params', 'tool_pipeline']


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


def build_pipeline(params: dict[str, Any], *,
                   model_factory: ModelFactory | None = None) -> Pipeline:
    """Build the engine and its router from validated parameters.

    Parameters
    ----------
    params : dict
        Validated parameters (:func:`load_params`,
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


@contextmanager
def _params_error(prefix: str) -> Iterator[None]:
    """Turn a :class:`ConfigError` inside into a :class:`ParamsError` of ``prefix: message``."""
    try:
        yield
    except ConfigError as exc:
        raise ParamsError(f'{prefix}: {exc}') from None


def load_params(path: Path | None = None, *, model: str | None = None, why: str = '',
                node_name: str = NODE_NAME, namespace: str = '/') -> dict[str, Any]:
    """Return validated parameters from a ``ros__parameters`` file, or the defaults.

    Parameters
    ----------
    path : Path, optional
        The file; None for the defaults.
    model : str, optional
        The ``model`` the tool works with: the parameters get it, and a file
        that sets another is refused (``navprop-tune`` fits the report's
        model only).
    why : str
        With ``model``: why another is refused, for the message.
    node_name, namespace : str
        The node whose sections of the file apply (as the live node's
        ``-r __node:=`` and ``-r __ns:=`` name it).

    Returns
    -------
    dict
        The complete, validated parameter set.

    Raises
    ------
    ParamsError
        A bad file or value (the message names it).
    """
    with _params_error('parameters'):
        params = validate(defaults()) if path is None else \
            load_params_file(Path(path), node_name=node_name, namespace=namespace)
    if model is None:
        return params
    given = {} if path is None else \
        read_params_file(Path(path), node_name=node_name, namespace=namespace)
    if given.get('model', model) != model:
        raise ParamsError(f'{path}: model: {why}; set model: {model}')
    with _params_error(str(path)):
        return validate(dict(params, model=model))


def tool_pipeline(params: dict[str, Any], *,
                  model_factory: ModelFactory | None = None) -> Pipeline:
    """Return :func:`build_pipeline` of ``params`` for a tool.

    Raises
    ------
    ParamsError
        Parameters the engine cannot use.
    """
    with _params_error('parameters'):
        return build_pipeline(params, model_factory=model_factory)
