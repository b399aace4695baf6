"""The aicd configuration: one YAML file, validated at start-up into typed objects.

Sections: ``driver`` (name + that driver's own ``params``), ``engine``, ``controller``,
``daemon``. Unknown keys are errors everywhere. Each section's model lives with the
code it configures; this module only assembles them and validates the driver's
``params`` with the model the named driver declares.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from aicd.configfile import ConfigError, SourceMap, dotted, load_yaml, load_yaml_file, validate
from aicd.control.config import ControllerConfig
from aicd.daemon.config import DaemonConfig
from aicd.engine.config import EngineConfig
from drivers.base import DriverParams


class DriverSection(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = Field(min_length=1, description="registered driver name (entry point)")
    params: dict[str, Any] = Field(default_factory=dict)


class AicdConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    driver: DriverSection
    engine: EngineConfig = Field(default_factory=EngineConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    daemon: DaemonConfig = Field(default_factory=DaemonConfig)


class LoadedConfig(BaseModel):
    """A validated config plus the driver's validated params and where it came from."""

    model_config = ConfigDict(frozen=True, arbitrary_types_allowed=True)
    source: str
    config: AicdConfig
    driver_params: DriverParams
    raw: dict[str, Any]


def _finish(data: Any, smap: SourceMap) -> LoadedConfig:
    from drivers.registry import DriverLoadError, load

    if not isinstance(data, dict):
        raise ConfigError([f"{smap.where(())}: (top level): expected a mapping of sections"])
    _check_plugin_params(data, smap)
    cfg = validate(AicdConfig, data, smap)
    try:
        driver_cls = load(cfg.driver.name)
    except DriverLoadError as exc:
        raise ConfigError([f"{smap.where(('driver', 'name'))}: driver.name: {exc}"]) from None
    params = validate(
        driver_cls.params_model, dict(cfg.driver.params), smap, prefix=("driver", "params")
    )
    return LoadedConfig(source=smap.path, config=cfg, driver_params=params, raw=data)


def _check_plugin_params(data: dict[str, Any], smap: SourceMap) -> None:
    """Validate each ``controller.laws.<name>`` with that law's params model first, so that
    a wrong key is reported at its own line (the model check repeats this without lines)."""
    from aicd.control import registry

    controller = data.get("controller")
    laws = controller.get("laws") if isinstance(controller, dict) else None
    if not isinstance(laws, dict):
        return
    for name, params in laws.items():
        if name in registry.BUILTIN or name not in registry.law_names():
            continue  # the model's check names the problem
        where = ("controller", "laws", name)
        try:
            model = registry.plugin(name).params_model
        except Exception as exc:  # a broken plug-in is a config problem, not a crash
            raise ConfigError(
                [f"{smap.where(where)}: {dotted(where)}: cannot load law {name!r}: {exc}"]
            ) from None
        if model is not None:
            validate(model, params, smap, prefix=where)


def load_config(path: str | Path) -> LoadedConfig:
    """Load and validate ``path``; raise :class:`ConfigError` naming file, line and key."""
    return _finish(*load_yaml_file(path))


def load_config_text(text: str, name: str = "<string>") -> LoadedConfig:
    return _finish(*load_yaml(text, name))


DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "config" / "sim.yaml"
