%YAML 1.2
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 540.12345678901204, 0., 321.5, 0., 539.87654321000002, 239.,
       0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.059999999999999998, 0.012, 0.00050000000000000001,
       -0.00029999999999999997, 0.001 ]
