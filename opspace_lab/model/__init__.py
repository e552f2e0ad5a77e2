"""model: what is known about the arm, with no simulation in it.

Owns: robot (the robot's descriptor, robots/<name>/robot.toml, and its MJCF's kinematics, limits, rest posture and
SL's gains, read once), packed (the packed arrays' layouts, one table each), params (inertial parameter
sets: reading, writing, physical validity, perturbation), dynamics (the controllers' pinocchio rigid-body model:
M, C + g, J, J-dot q-dot and the hand pose in one pass), spatial (quaternions and eq. (72): the only place
quaternion order converts), geometry (the visual shapes and link names), filters (SL's discrete-time
Butterworth filter and filtered numerical derivatives, shared by the plant's sensing and controllers 1-3).
May import: numpy, mujoco, pinocchio, numba (per-step kernels). Nothing else of the lab.
"""
