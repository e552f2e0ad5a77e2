"""record: rerun recordings, written and read back; a sink that knows arrays and the robot, not runs.

Owns: writer (one RecordingStream per run, Arrow-batched columns, the 3D scene, events, blueprints), reader
(reading a .rrd column-wise, inspect, compare).
May import: model (geometry, spatial) and rerun / pyarrow. Never control, plant, run or above.
"""
