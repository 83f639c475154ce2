image_width: 1920
image_height: 1080
camera_name: calibrated_microscope
camera_matrix:
  rows: 3
  cols: 3
  data: [40117.924740547904, 0.0, 959.5, 0.0, 40115.935688879654, 539.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.295531568618683, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [40111.14048379804, 0.0, 959.5000000000001, 0.0, 0.0, 40113.791237108344, 539.5, 0.0, 0.0, 0.0, 1.0, 0.0]
