%YAML:1.0
---
calibration_time: "Sat 12 Dec 2026 10:00:00 CET"
nr_of_frames: 25
image_width: 640
image_height: 480
board_width: 9
board_height: 6
square_size: 2.5e-02
flags: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 5.4e+02, 0., 3.21e+02, 0., 5.4e+02, 2.385e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -6.0e-02, 1.2e-02, 5.0e-04, -3.0e-04, 0. ]
avg_reprojection_error: 2.1e-01
