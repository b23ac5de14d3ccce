"""pnmpc_core: the math of passivity-based NMPC for a free-flying multi-arm robot.

Pure numpy, Pinocchio and OSQP; no ROS. The paper's symbols: q, v (= nu), mu, Lambda,
Gamma, J, Jbar, N, F_s. See docs/glossary.md.
"""

from .description import RobotDescription, load_robot_description
from .errors import PnmpcError
from .model import RobotModel, TaskLayout, Workspace

__all__ = ["PnmpcError", "RobotDescription", "RobotModel", "TaskLayout", "Workspace", "load_robot_description"]
