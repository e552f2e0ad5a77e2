"""opspace-lab: Nakanishi et al. (IJRR 2008), "Operational Space Control: A Theoretical and Empirical
Comparison", as an interactive lab on the simulated 7-DOF Sarcos Master Arm."""

from .controllers import CONTROLLERS, Controller, ControllerInfo, controller_info, make_controller
from .dynamics import ControllerModel, RigidBodyTerms, controller_model
from .experiment import PRESETS, RunResult, run_experiment
from .gains import Gains, paper_gains
from .robot import Robot, load_robot
from .sim import PHYSICS_RATE, Simulation
from .spatial import orientation_error, quat_error_eq72
from .target import Target
from .tasks import TASKS, Task, get_task

__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS", "Controller", "ControllerInfo", "ControllerModel", "Gains", "PHYSICS_RATE", "PRESETS", "Robot",
    "RigidBodyTerms", "RunResult", "Simulation", "TASKS", "Target", "Task", "controller_info", "controller_model",
    "get_task", "load_robot", "make_controller", "orientation_error", "paper_gains", "quat_error_eq72",
    "run_experiment",
]
