"""Object families whose names and dimensions code outside spd-sim needs (scripted operators, tests).

    from spd_sim.assets import jenga
    jenga.N_LAYERS, jenga.BRICK_SIZE_M            # the 18-layer tower, brick (l, w, h) [m]

Each family is one module of procedural MjSpec objects; its `__all__` is its public part:

    bottles   bottles of several shapes and the open bin (`BIN_NAME`) they are tossed into
    jenga     Jenga bricks and their layouts (tower, dominoes)
    mugs      mugs with handles and the mug tree (`TREE_NAME`, `HOOKS`) to hang them on
"""

from spd_sim._assets import bottles as bottles
from spd_sim._assets import jenga as jenga
from spd_sim._assets import mugs as mugs

__all__ = ["bottles", "jenga", "mugs"]
