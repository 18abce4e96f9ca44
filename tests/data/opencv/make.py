"""Writes the OpenCV calibration fixtures of tests/calib_import.rs with OpenCV's own FileStorage,
and the rays OpenCV computes for a few pixels, so the import is tested against OpenCV, not against
our reading of it. Run: pip install opencv-python-headless numpy && python3 make.py"""
import json
import cv2
import numpy as np

W, H = 640, 480
pix = np.array([[0.0, 0.0], [319.5, 239.5], [639.0, 479.0], [100.25, 400.75], [600.0, 20.0]])

def store(name, K, D, w=W, h=H):
    for ext in ("yml", "json"):
        fs = cv2.FileStorage(f"{name}.{ext}", cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", w)
        fs.write("image_height", h)
        fs.write("camera_matrix", K)
        fs.write("distortion_coefficients", D)
        fs.release()

rays = {}
K = np.array([[540.123456789012, 0, 321.5], [0, 539.87654321, 239.0], [0, 0, 1]])
D5 = np.array([[-0.06, 0.012, 0.0005, -0.0003, 0.001]])
store("pinhole5", K, D5)
u = cv2.undistortPoints(pix.reshape(-1, 1, 2), K, D5, None, None,
                        criteria=(3, 100, 1e-15)).reshape(-1, 2)
back = cv2.projectPoints(np.hstack([u, np.ones((len(u), 1))]), np.zeros(3), np.zeros(3), K, D5)[0]
assert np.abs(back.reshape(-1, 2) - pix).max() < 1e-9, back
rays["pinhole5"] = u.tolist()

D14 = np.zeros((1, 14)); D14[0, :5] = D5[0]
store("pinhole14", K, D14)
rays["pinhole14"] = u.tolist()

Kf = np.array([[163.0123456789, 0, 256.0], [0, 162.9876543211, 255.5], [0, 0, 1]])
Df = np.array([[0.012, -0.004, 0.0007, -0.0001]])
pf = np.array([[0.0, 256.0], [255.5, 255.5], [400.0, 100.0], [480.0, 330.0], [256.0, 10.0]])
store("fisheye", Kf, Df, 512, 512)
uf = cv2.fisheye.undistortPoints(pf.reshape(-1, 1, 2), Kf, Df,
                                 criteria=(3, 100, 1e-15)).reshape(-1, 2)
# Every pixel must be inside the lens's invertible range: OpenCV's own round trip returns it.
back = cv2.fisheye.distortPoints(uf.reshape(-1, 1, 2), Kf, Df).reshape(-1, 2)
assert np.abs(back - pf).max() < 1e-9, back
rays["fisheye"] = uf.tolist()
rays["fisheye_pixels"] = pf.tolist()
rays["pixels"] = pix.tolist()

Ks = Kf.copy(); Ks[0, 1] = 0.004 * Kf[0, 0]
store("fisheye_skew", Ks, Df, 512, 512)

with open("rays.json", "w") as f:
    json.dump({"opencv": cv2.__version__, **rays}, f, indent=1)
