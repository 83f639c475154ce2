# The paper's microscope camera (controller/kinematics/camera.py DEFAULT_INTRINSICS), as a ROS
# camera_info file (the format camera_calibration writes and camera_info_manager reads).
# 1920x1080, principal point at the centre, square pixels, fx = fy = 375 / tan(0.55 deg)
# (= 39064.10429223319 px, written to full double precision), no distortion.
image_width: 1920
image_height: 1080
camera_name: paper_microscope
camera_matrix:
  rows: 3
  cols: 3
  data: [39064.10429223319, 0.0, 960.0, 0.0, 39064.10429223319, 540.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [39064.10429223319, 0.0, 960.0, 0.0, 0.0, 39064.10429223319, 540.0, 0.0, 0.0, 0.0, 1.0, 0.0]
