%YAML 1.2
---
image_width: 512
image_height: 512
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 163.0123456789, 0.65204938271559998, 256., 0., 162.9876543211,
       255.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 4
   dt: d
   data: [ 0.012, -0.0040000000000000001, 0.00069999999999999999,
       -0.0001 ]
