"""Pure numpy kernels: kinematics, plant, hydro, current, plan, formation, controller, channel, kalman, imm.

Every function here is pure and batched over leading axes; nothing imports torch, pandas, Hydra or does I/O.
"""
