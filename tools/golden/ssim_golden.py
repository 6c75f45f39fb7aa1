"""Golden vectors for the metrics node's SSIM, from scikit-image.

Cases: smooth depth-like images with noise, edges and a constant image, at sizes that
exercise the border handling. Each case stores both images, scikit-image's mean SSIM and
its full SSIM map, with Wang et al.'s settings:
gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.

    python3 -m venv /tmp/ssim && /tmp/ssim/bin/pip install scikit-image==0.26.0
    /tmp/ssim/bin/python tools/golden/ssim_golden.py > nodes/metrics/tests/golden/ssim.json
"""

import json

import numpy as np
import skimage
from skimage.metrics import structural_similarity


def case(rng, h, w, kind):
    y, x = np.mgrid[0:h, 0:w] / max(h, w)
    a = 0.4 + 0.3 * np.sin(3 * x + 2 * y)
    if kind == "edges":
        a = np.where(x > 0.5, 0.8, 0.3) + 0.05 * np.cos(9 * y)
    a = np.clip(a + 0.03 * rng.standard_normal((h, w)), 0, 1)
    b = np.clip(a + 0.08 * rng.standard_normal((h, w)) + 0.05 * x, 0, 1)
    if kind == "constant":
        b = np.full((h, w), 0.5)
    mssim, smap = structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
                                        use_sample_covariance=False, data_range=1.0,
                                        full=True)
    return dict(kind=kind, h=h, w=w, a=a.ravel().tolist(), b=b.ravel().tolist(),
                mssim=float(mssim), map=smap.ravel().tolist())


def main():
    rng = np.random.default_rng(7)
    cases = [case(rng, 24, 40, "smooth"), case(rng, 33, 17, "edges"),
             case(rng, 20, 24, "constant")]
    print(json.dumps(dict(skimage=skimage.__version__, cases=cases)))


if __name__ == "__main__":
    main()
