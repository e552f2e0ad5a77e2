"""opspace-lab: Nakanishi et al. (IJRR 2008), "Operational Space Control: A Theoretical and Empirical
Comparison", as an interactive lab on the simulated 7-DOF Sarcos Master Arm.

The parts, imported one way (a test checks it): model <- control, plant, record <- run <- studies, identify
<- server <- cli, perf. Each subpackage's docstring says what it owns and what it may import."""

from importlib import import_module

# The public names, imported on first use (PEP 562): `opspace-lab inspect` and `compare` read recordings without
# loading pinocchio, MuJoCo and numba (about 135 MB of a process's memory).
_WHERE = {
    "CONTROLLERS": "control.catalog", "ControllerInfo": "control.catalog", "controller_info": "control.catalog",
    "Gains": "control.gains", "paper_gains": "control.gains", "Controller": "control.law",
    "make_controller": "control.registry", "Target": "control.target", "TASKS": "control.tasks",
    "Task": "control.tasks", "get_task": "control.tasks", "ControllerModel": "model.dynamics",
    "RigidBodyTerms": "model.dynamics", "controller_model": "model.dynamics", "Robot": "model.robot",
    "load_robot": "model.robot", "orientation_error": "model.spatial", "quat_error_eq72": "model.spatial",
    "PHYSICS_RATE": "plant.simulation", "Simulation": "plant.simulation", "PRESETS": "run.experiment",
    "RunResult": "run.experiment", "run_experiment": "run.experiment",
}


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(import_module(f".{_WHERE[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS", "Controller", "ControllerInfo", "ControllerModel", "Gains", "PHYSICS_RATE", "PRESETS", "Robot",
    "RigidBodyTerms", "RunResult", "Simulation", "TASKS", "Target", "Task", "controller_info", "controller_model",
    "get_task", "load_robot", "make_controller", "orientation_error", "paper_gains", "quat_error_eq72",
    "run_experiment",
]
