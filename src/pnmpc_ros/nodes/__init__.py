"""The suite's five nodes, one module each, as the paper's CSCIs: ``plant_simulator``,
``process_model``, ``kinematics``, ``pnmpc_controller``, ``reference_generator``; ``base`` holds
what they share. Run one: ``python -m pnmpc_ros.node NAME --ros-args --params-file config/suite.yaml``.
"""

from __future__ import annotations

from collections.abc import Callable

from ..wiring import topology as topo
from .base import SuiteNode
from .kinematics import KinematicsNode
from .plant_simulator import PlantSimulator
from .pnmpc_controller import ControllerNode
from .process_model import ProcessModelNode
from .reference_generator import ReferenceGenerator

#: The node classes by node name: each takes no argument (its parameters come from ROS).
NODE_CLASSES: dict[str, Callable[[], SuiteNode]] = {
    topo.PLANT: PlantSimulator,
    topo.PROCESS: ProcessModelNode,
    topo.KINEMATICS: KinematicsNode,
    topo.CONTROLLER: ControllerNode,
    topo.REFERENCE: ReferenceGenerator,
}
