"""bt: the py_trees behaviour tree, its blackboard, tick loop and the safety guard above it.

May import skills, plan, interaction, perception, logbook, hal and sim. (Empty so far.)
"""
