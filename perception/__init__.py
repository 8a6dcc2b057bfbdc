"""perception: one RGB-D frame -> box masks (YOLO11n-seg or geometric) -> a scene; pointing.

May import hal and sim. Modules: segment (YOLO and geometric segmenters), features
(box measurements), perceive (frame -> scene, ids, repair), pointing (fingertip and ray
methods), dataset + training (rendered data, YOLO11n-seg training), evaluate, draw, errors.
"""
