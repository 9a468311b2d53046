"""Independent references for `btf compare`: scikit-image.

Input: a JSON file with `lab_pairs` ([[L1,a1,b1,L2,a2,b2], ...]), `colors`
(8-bit sRGB triples) and the paths of two PNG images. Output: JSON with
skimage's CIEDE2000 of each pair, rgb2lab of each colour, and SSIM/MSE of
the two images (per channel, averaged — skimage's channel_axis).
"""
import json
import sys

import numpy as np
from skimage.color import deltaE_ciede2000, rgb2lab
from skimage.io import imread
from skimage.metrics import structural_similarity


def main(path):
    case = json.load(open(path))
    pairs = np.array(case["lab_pairs"], dtype=float)
    de = deltaE_ciede2000(pairs[:, :3], pairs[:, 3:])
    colors = np.array(case["colors"], dtype=np.uint8).reshape(-1, 1, 3)
    lab = rgb2lab(colors).reshape(-1, 3)
    a = imread(case["image_a"])[..., :3].astype(float)
    b = imread(case["image_b"])[..., :3].astype(float)
    ssim = structural_similarity(
        a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=255, channel_axis=-1
    )
    mse = float(np.mean((a - b) ** 2))
    print(json.dumps({"ciede2000": de.tolist(), "lab": lab.tolist(), "ssim": float(ssim), "mse": mse}))


if __name__ == "__main__":
    main(sys.argv[1])
