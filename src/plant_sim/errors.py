"""The one error class of plant_sim."""


class PlantError(Exception):
    """Anything the plant rejects: a bad setting, a command of the wrong shape, a NaN."""
