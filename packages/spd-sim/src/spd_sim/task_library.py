"""The built-in tasks of the collected dataset, registered on import of `spd_sim.tasks`."""

from __future__ import annotations

from spd_sim.tasks import Task, register

# Jenga
register(
    Task(
        "jenga_tower_extract",
        "jenga",
        "Push a block out of the middle of the tower, pull it free without "
        "toppling the tower, and place it on top.",
        60.0,
        {"layout": "tower"},
        rubric="jenga",
    )
)
register(
    Task(
        "jenga_hollow_tower",
        "jenga",
        "Build a hollow tower from the bricks.",
        90.0,
        {"layout": "loose", "n_bricks": 12},
    )
)
register(
    Task("jenga_tower", "jenga", "Stack the bricks into a tower.", 90.0, {"layout": "loose", "n_bricks": 12})
)
register(
    Task(
        "jenga_dominos",
        "jenga",
        "Stand the bricks up as dominoes in a row, then knock them over.",
        90.0,
        {"layout": "row", "n_bricks": 8},
    )
)
register(
    Task(
        "jenga_criss_cross",
        "jenga",
        "Stack the bricks criss-cross, each layer turned 90 degrees.",
        90.0,
        {"layout": "loose", "n_bricks": 9},
    )
)
register(
    Task(
        "jenga_handover_l2r",
        "jenga",
        "Pick up a brick with the left hand, hand it to the right hand and put it down on the right.",
        30.0,
        {"layout": "loose", "n_bricks": 3},
    )
)
register(
    Task(
        "jenga_handover_r2l",
        "jenga",
        "Pick up a brick with the right hand, hand it to the left hand and put it down on the left.",
        30.0,
        {"layout": "loose", "n_bricks": 3},
    )
)
