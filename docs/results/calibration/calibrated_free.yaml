image_width: 1920
image_height: 1080
camera_name: calibrated_all_free
camera_matrix:
  rows: 3
  cols: 3
  data: [40101.913457399445, 0.0, 1079.385096295756, 0.0, 40100.252726464765, 181.65938463764454, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.0717657621037186, -182.4899573867554, 0.0015874252177667768, -9.063732132771538e-05, -0.021459912755155252]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [40097.8171581178, 0.0, 1079.4187617266768, 0.0, 0.0, 40100.866659739186, 181.66696852045786, 0.0, 0.0, 0.0, 1.0, 0.0]
