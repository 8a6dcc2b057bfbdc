"""plan: graph planning over the Box Relations Graph (networkx): sequences, supports, schedules.

Pure graph logic over what sim measured. May import hal and sim. (Empty so far.)
"""
