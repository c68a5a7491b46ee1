"""Typed configuration: plain values, validated once at the CLI edge (DESIGN §10).

- :mod:`uuvgrukf.config.groups`, :mod:`uuvgrukf.config.scenario` and :mod:`uuvgrukf.config.learning`: one
  frozen dataclass per concern (``conf/<group>/*.yaml`` mirrors them), each with its own ``check()``
  (:mod:`uuvgrukf.config.rules`);
- :mod:`uuvgrukf.config.checks`: :func:`validate`, the group checks plus the rules across groups;
- :mod:`uuvgrukf.config.load`: :func:`load` (plain dict -> validated :class:`Config`) and :func:`to_dict`.
"""

from uuvgrukf.config.checks import check_across_groups, validate
from uuvgrukf.config.groups import (
    ESTIMATORS,
    FAMILIES,
    GRU_ESTIMATORS,
    PAPER_ESTIMATORS,
    ChannelConfig,
    ChannelKind,
    Config,
    ControllerConfig,
    CurrentConfig,
    EvaluateConfig,
    Fading,
    FormationConfig,
    GenerateConfig,
    HoldRates,
    KalmanConfig,
    KFBackendKind,
    LeaderMode,
    MacKind,
    MetricsConfig,
    Modulation,
    PathsConfig,
    PlantConfig,
    SimBackend,
    SimConfig,
    Switching,
    Transition,
)
from uuvgrukf.config.learning import (
    Features,
    GainKind,
    HistoryKind,
    LRSchedule,
    Optimizer,
    PredictorConfig,
    PredictorTarget,
    TrainConfig,
)
from uuvgrukf.config.load import load, to_dict
from uuvgrukf.config.scenario import (
    LawnmowerConfig,
    RandomConfig,
    ScenarioConfig,
    ScenarioKind,
    WaypointsConfig,
    YoyoConfig,
)

__all__ = [
    "ESTIMATORS",
    "FAMILIES",
    "GRU_ESTIMATORS",
    "PAPER_ESTIMATORS",
    "ChannelConfig",
    "ChannelKind",
    "Config",
    "ControllerConfig",
    "CurrentConfig",
    "EvaluateConfig",
    "Fading",
    "Features",
    "FormationConfig",
    "GainKind",
    "GenerateConfig",
    "HistoryKind",
    "HoldRates",
    "KFBackendKind",
    "KalmanConfig",
    "LRSchedule",
    "LawnmowerConfig",
    "LeaderMode",
    "MacKind",
    "MetricsConfig",
    "Modulation",
    "Optimizer",
    "PathsConfig",
    "PlantConfig",
    "PredictorConfig",
    "PredictorTarget",
    "RandomConfig",
    "ScenarioConfig",
    "ScenarioKind",
    "SimBackend",
    "SimConfig",
    "Switching",
    "TrainConfig",
    "Transition",
    "WaypointsConfig",
    "YoyoConfig",
    "check_across_groups",
    "load",
    "to_dict",
    "validate",
]
