"""The Intel RealSense D455 backend (pyrealsense2): the driver and recordings of the
simulated camera that it plays back."""
