"""Model layer: the typed, validated data a mission is made of.

The mission and its YAML reader (:mod:`.mission`, :mod:`.mission_parsing`), the scene of
extracted targets (:mod:`.scene`), events (:mod:`.events`), the task-window and clause
label types shared by spec and plan (:mod:`.labels`) and the plan with its fine sampling
(:mod:`.plan`). Imports only the kernel and maths layers.
"""
