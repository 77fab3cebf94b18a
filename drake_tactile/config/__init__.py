"""Typed configuration of every experiment knob.

Each knob lives in a dataclass with a documented default and its ``RULES`` (what it may
hold); YAML files are read with pydrake's ``yaml_load_typed``, which rejects unknown keys,
so a typo in a config file is an error that names the key. ``load_config`` /
``dump_config`` are the only YAML entry points; ``config_hash`` keys on-disk caches by the
config that made them; ``check_config`` checks every value of a config (``resolve`` calls
it first). The classes live by area (scene, motion, sensing, control, learning,
experiment); everything is importable from here.
"""

from drake_tactile.config.check import (FINITE, FRACTION, NONNEGATIVE, POSITIVE, ConfigError, Rule, apply_override,
                                        changed_fields, check_config, field_names, field_type)
from drake_tactile.config.control import (DEFAULT_PRIOR_MASS, OBSERVATION_FILTER_HZ, ControlConfig, KalmanConfig,
                                          ModelBasedConfig)
from drake_tactile.config.experiment import MAX_TRIALS, ExperimentConfig, MassScheduleConfig
from drake_tactile.config.io import config_hash, dump_config, load_config, read_config_text, replace
from drake_tactile.config.learning import INPUT_FILTER_HZ, LearningConfig, LwprParams
from drake_tactile.config.motion import DataConfig, EightConfig, ExcitationConfig, LineConfig, PidConfig, TrajectoryConfig
from drake_tactile.config.scene import MAX_OBJECT_MASS, SceneConfig
from drake_tactile.config.sensing import DisturbanceConfig, SensingConfig

__all__ = ["ConfigError", "Rule", "POSITIVE", "NONNEGATIVE", "FRACTION", "FINITE", "check_config", "changed_fields",
           "apply_override", "field_names", "field_type", "load_config", "dump_config", "config_hash", "replace", "SceneConfig",
           "EightConfig", "LineConfig", "TrajectoryConfig", "PidConfig", "ExcitationConfig", "DataConfig",
           "SensingConfig", "DisturbanceConfig", "OBSERVATION_FILTER_HZ", "KalmanConfig", "ModelBasedConfig", "ControlConfig", "LwprParams",
           "INPUT_FILTER_HZ", "LearningConfig", "MassScheduleConfig", "ExperimentConfig", "MAX_OBJECT_MASS",
           "MAX_TRIALS", "read_config_text", "DEFAULT_PRIOR_MASS"]
