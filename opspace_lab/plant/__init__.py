"""plant: the simulated robot, MuJoCo as the one owner of MjData, and what makes it "real".

Owns: simulation (the MJCF plant: stepping, readings of one instant, applied forces), presets (what differs
between plant and controller model, with sources; the knobs; scripted pushes and replayed ones), sensing (noise,
SL's sensor filter, velocity by backward difference), actuation (the delay line and the actuator's first-order lag).
May import: model. Never control (the plant knows torques, not laws), record, run or above.
"""
