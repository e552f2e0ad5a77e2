"""opspace-lab: Nakanishi et al. (IJRR 2008), "Operational Space Control: A Theoretical and Empirical
Comparison", as an interactive lab on the simulated 7-DOF Sarcos Master Arm.

The parts, imported one way (a test checks it): model <- control, plant, record <- run <- studies, identify
<- server <- cli, perf. Each subpackage's docstring says what it owns and what it may import."""

from .control.catalog import CONTROLLERS, ControllerInfo, controller_info
from .control.gains import Gains, paper_gains
from .control.law import Controller
from .control.registry import make_controller
from .control.target import Target
from .control.tasks import TASKS, Task, get_task
from .model.dynamics import ControllerModel, RigidBodyTerms, controller_model
from .model.robot import Robot, load_robot
from .model.spatial import orientation_error, quat_error_eq72
from .plant.simulation import PHYSICS_RATE, Simulation
from .run.experiment import PRESETS, RunResult, run_experiment

__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS", "Controller", "ControllerInfo", "ControllerModel", "Gains", "PHYSICS_RATE", "PRESETS", "Robot",
    "RigidBodyTerms", "RunResult", "Simulation", "TASKS", "Target", "Task", "controller_info", "controller_model",
    "get_task", "load_robot", "make_controller", "orientation_error", "paper_gains", "quat_error_eq72",
    "run_experiment",
]
