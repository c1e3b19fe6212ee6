"""The built-in tasks of the collected dataset, registered on import of `spd_sim._tasks`."""

from __future__ import annotations

from spd_sim._tasks import Task, register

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
        success_score=1,  # pushed out with the tower standing (what the scripted operator demonstrates)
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
register(
    Task(
        "jenga_slide_across",
        "jenga",
        "Slide a brick across the table to the other side: the hand on its side pushes it to the middle, "
        "the other hand takes over and pushes it on to its own side.",
        30.0,
        {"layout": "loose", "n_bricks": 3},
        rubric="brick_relay",  # given, taken over, delivered (success: all three)
    )
)


# Spelling blocks
def _spelling_prompt(values: dict) -> str:
    return (
        f"Spell the word {values['spelling/word']} with the letter blocks: put its letters in a row, "
        "left to right as seen from the robot, and leave the other blocks aside."
    )


register(
    Task(
        "spelling_blocks_spelling",
        "spelling_blocks",
        _spelling_prompt,
        60.0,
        {"word": True, "n_distractors": 2},
        rubric="spelling_first_letter",  # scores the first step only (the word's first letter on its mark)
    )
)
register(
    Task(
        "spelling_blocks_sort_and_unload",
        "spelling_blocks",
        "Unload all the blocks from the tray onto the table and sort them into groups by colour.",
        75.0,
        {"layout": "tray", "n_blocks": 8, "n_vowels": 3},
    )
)
register(
    Task(
        "spelling_blocks_pyramid",
        "spelling_blocks",
        "Build a pyramid from the six blocks: three in a row on the table, two on top of them, one on top.",
        60.0,
        {"n_blocks": 6, "n_vowels": 2, "uniform_edge": True},
    )
)
register(
    Task(
        "spelling_blocks_sort_vowels_consonants",
        "spelling_blocks",
        "Sort the blocks: vowels (the red, orange and yellow blocks) to the left, consonants to the right.",
        60.0,
        {"n_blocks": 8, "n_vowels": 3},
        rubric="sort_vowels_consonants",
        success_score=1,  # the vowels on the left (what the scripted operator demonstrates reliably)
    )
)

# Mugs
register(
    Task(
        "mugs_hang_mug",
        "mugs",
        "Pick up the mug, hand it over to the other hand, and hang it by its handle on a hook of the mug tree.",
        45.0,
        {"n_mugs": 1},
        rubric="mug_hanging",
    )
)
register(
    Task(
        "mugs_move_across",
        "mugs",
        "Pick up the mug and set it down upright on the other side of the table.",
        30.0,
        {"n_mugs": 1},
        rubric="mug_across",  # lifted, then standing on the other side, released (success: both)
    )
)

# Dishes
register(
    Task(
        "dishes_rack_dishes",
        "dishes",
        "Pick up each plate and stand it upright in a slot of the dish rack.",
        60.0,
        {"layout": "table", "n_plates": 2},
        rubric="plate_racking",
        # A plate lifted: the scripted operator racks one on 3/10 held-out seeds (spd-vr README).
        success_score=1,
    )
)
register(
    Task(
        "dishes_plate_dishes",
        "dishes",
        "Take the plates out of the dish rack and lay them flat on the table, one in front of each hand.",
        60.0,
        {"layout": "racked", "n_plates": 2},
        rubric="plate_placing",
    )
)

# Cups
register(
    Task(
        "cups_pyramid",
        "cups",
        "Build a pyramid from the six cups, upside down: three on the table, two on them, one on top.",
        45.0,
        {"layout": "nested", "stacks": [3, 3]},
        rubric="cup_stacking",
        success_score=4,  # 4 of 8, e.g. a nest apart and the bottom row (what the scripted operator reaches)
    )
)
register(
    Task(
        "cups_stack_two_threes",
        "cups",
        "Turn each stack of three cups into a small pyramid: two cups upside down side by side, one on top.",
        40.0,
        {"layout": "nested", "stacks": [3, 3]},
        rubric="cup_pyramids_of_three",  # success: all 8 (scripted operator: 9/10 held out, spd-vr README)
    )
)
register(
    Task(
        "cups_unstack",
        "cups",
        "Take the cup pyramid down from the top and nest all six cups into one stack.",
        40.0,
        {"layout": "pyramid", "rows": [3, 2, 1]},
    )
)

# Bottles
register(
    Task(
        "bottles_toss_in_bin",
        "bottles",
        "Pick up the bottles one by one and toss each into the bin.",
        60.0,
        {"n_bottles": 4},
        rubric="bottles_in_bin",
        success_score=1,  # one bottle in the bin
    )
)
register(
    Task(
        "bottles_stand_on_mark",
        "bottles",
        "Pick up a bottle and stand it upright on the white mark on the table.",
        40.0,
        {"n_bottles": 3, "mark": True},
        rubric="bottle_on_mark",  # lifted, then standing on the mark, released (success: both)
    )
)
