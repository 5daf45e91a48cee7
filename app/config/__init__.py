"""Typed, validated, frozen testbed configuration.

The YAML files of the config directory (:func:`config_dir`: ``app/config_data/`` shipped in
the package, or ``$MGEMU_CONFIG_DIR``) are loaded into :class:`Config`. Unknown keys, wrong
types, NaN, infinities and values outside a physical range raise
:class:`~app.errors.ConfigError` whose message names the YAML path and the allowed range,
e.g. ``controller.C[2]: must be >= 0.0, got -1``.

Layering: ``default.yaml`` describes the testbed; an experiment file in ``experiments/`` is
merged over it (nested mappings merge, everything else replaces); ``--set KEY=VALUE``
overrides come last (``KEY`` may index a vector: ``controller.C[2]=0.5``).

A :class:`Config` is frozen: code that needs other values makes a validated copy with
:func:`with_values` (``with_values(cfg, {"loop.pacing": "free"})``), never assigns.

The package by concern: :mod:`.paths` (the config directory), :mod:`.base` (constants,
field types), the sections (:mod:`.arm`, :mod:`.robot`, :mod:`.controller`,
:mod:`.hardware`, :mod:`.experiment`), :mod:`.root` (:class:`Config`), :mod:`.validation`
(messages naming the YAML path), :mod:`.overrides` (``--set``, :func:`with_values`) and
:mod:`.loading` (:func:`load`, :func:`to_yaml`). Import from ``app.config``.
"""

from __future__ import annotations

from app.config.arm import (
    ArmConfig,
    ArmLength7,
    EncoderConfig,
    IKConfig,
    LoopConfig,
    SensorConfig,
    ServoConfig,
    WorkspaceConfig,
)
from app.config.base import (
    ARM_SERVO_PERIOD_S,
    ARM_WATCHDOG_CYCLES,
    ESCAPE_VELOCITY_M_S,
    G_EARTH,
    GRAVITY_PRESETS,
    POSTURE_NAME,
    Deg180,
    HostName,
    Pos_W,
    Twist6,
    Vec6,
    check_host,
)
from app.config.controller import (
    CompensationConfig,
    ControllerConfig,
    DelayCompensationConfig,
    GravityConfig,
    SafetyConfig,
)
from app.config.experiment import (
    ASTEROID_LIGHT_TIME_S,
    LIGHT_SECONDS_PER_AU,
    LINK_PRESETS,
    ConsoleConfig,
    ExperimentConfig,
    LinkConfig,
    PulseConfig,
)
from app.config.hardware import ArmBridgeConfig, HardwareConfig, NetFTConfig
from app.config.loading import (
    deep_merge,
    experiment_path,
    list_experiments,
    load,
    read_yaml,
    to_yaml,
)
from app.config.overrides import apply_override, parse_key, parse_override, with_values
from app.config.paths import CONFIG_DIR, CONFIG_DIR_ENV, PACKAGE_CONFIG_DIR, config_dir
from app.config.robot import Limb3, LimbConfig, RobotConfig, SurfaceConfig
from app.config.root import Config
from app.config.validation import (
    MAX_ERROR_LINES,
    Key,
    boolean_hint,
    format_path,
    range_of,
    validate,
)
from app.errors import ConfigError  # raised by load and validate: importable from here too

__all__ = [
    "ConfigError",
    "ARM_SERVO_PERIOD_S",
    "ARM_WATCHDOG_CYCLES",
    "ASTEROID_LIGHT_TIME_S",
    "ArmBridgeConfig",
    "ArmConfig",
    "ArmLength7",
    "CONFIG_DIR",
    "CONFIG_DIR_ENV",
    "CompensationConfig",
    "Config",
    "ConsoleConfig",
    "ControllerConfig",
    "Deg180",
    "DelayCompensationConfig",
    "ESCAPE_VELOCITY_M_S",
    "EncoderConfig",
    "ExperimentConfig",
    "GRAVITY_PRESETS",
    "G_EARTH",
    "GravityConfig",
    "HardwareConfig",
    "HostName",
    "IKConfig",
    "Key",
    "LIGHT_SECONDS_PER_AU",
    "LINK_PRESETS",
    "Limb3",
    "LimbConfig",
    "LinkConfig",
    "LoopConfig",
    "MAX_ERROR_LINES",
    "NetFTConfig",
    "PACKAGE_CONFIG_DIR",
    "POSTURE_NAME",
    "Pos_W",
    "PulseConfig",
    "RobotConfig",
    "SafetyConfig",
    "SensorConfig",
    "ServoConfig",
    "SurfaceConfig",
    "Twist6",
    "Vec6",
    "WorkspaceConfig",
    "apply_override",
    "check_host",
    "config_dir",
    "deep_merge",
    "experiment_path",
    "boolean_hint",
    "format_path",
    "list_experiments",
    "load",
    "parse_key",
    "parse_override",
    "range_of",
    "read_yaml",
    "to_yaml",
    "validate",
    "with_values",
]
