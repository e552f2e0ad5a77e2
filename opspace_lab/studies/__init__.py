"""studies: what the lab measures over many runs. bench (Tables 1-2 beside the paper's, Figs. 3-6), sweep (RMS
against a knob or gain), push (the push test of Extension 5), costs (a closed-loop step against a bare mj_step).
May import: model, control, plant, record, run. Never identify (a sibling), server or cli.
"""
