"""perception: one RGB-D frame -> box masks (YOLO11n-seg or geometric) -> a scene; pointing.

May import hal and sim. (Empty so far.)
"""
