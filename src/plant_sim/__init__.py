"""plant_sim: the truth plant of the space robot, on MuJoCo."""

from .errors import PlantError
from .plant import Measurement, Plant, PlantSettings, load_plant_settings

__all__ = ["Measurement", "Plant", "PlantError", "PlantSettings", "load_plant_settings"]
