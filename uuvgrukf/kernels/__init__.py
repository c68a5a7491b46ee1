"""Pure numpy kernels: kinematics, plant, current, plan, formation, controller, channel, kalman.

Every function here is pure and batched over leading axes; nothing imports torch, pandas, Hydra or does I/O.
"""
