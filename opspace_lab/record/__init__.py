"""record: rerun recordings, written and read back; a sink that knows arrays and the robot, not runs.

Owns: writer (one RecordingStream per run or live segment, Arrow-batched columns at their rates, the 3D scene,
events, blueprints, streams released), reader (reading only the named entities of a .rrd column-wise, torn files,
inspect, session folders, fork states, recorded pushes), guard (index entries inside their folder, a
file cut short said with the sim time it reads to), compare (labelled overlays for rerun's viewer).
May import: model (geometry, spatial) and rerun / pyarrow. Never control, plant, run or above.
"""
