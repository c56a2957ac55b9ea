"""dem_core: the stepping loop, state, kernels and plugin registry of dem-geomech.

The core never imports a plugin module: plugins are found through entry points
(:mod:`dem_core.registry`) and imported only when a scene names them.
"""

from dem_core.monitor import NumericalBlowUp
from dem_core.simulation import Simulation, TimeStepTooLarge
from dem_core.state import DOF_ALL, DOF_ROTATION, DOF_TRANSLATION, SceneBuilder, State

__all__ = ["Simulation", "State", "SceneBuilder", "NumericalBlowUp", "TimeStepTooLarge",
           "DOF_ALL", "DOF_ROTATION", "DOF_TRANSLATION"]
__version__ = "0.1.0"
