"""core: the values every layer and every real driver shares.

Scene format v1 (shelf, boxes, colours), contacts between boxes by geometry,
geometric repair of perceived scenes, camera intrinsics with lens distortion,
poses and frames, and calibration. Imports no physics engine and no learning
framework (import-linter forbids pybullet and torch here): a camera driver, the
kiosk and perception load none of them for a dataclass.
"""
