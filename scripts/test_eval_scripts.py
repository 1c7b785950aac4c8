#!/usr/bin/env python3
"""Known-answer checks for scripts/sgbm_baseline.py: the numpy colour-map port
against the expectations of host-sim/src/io/colormap.rs's unit tests, the metrics
against host-sim/src/eval/metrics.rs's, the hole filling and the PFM reader.

    scripts/.venv/bin/python scripts/test_eval_scripts.py     (or: pytest scripts/)
"""

import os
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sgbm_baseline as sb  # noqa: E402

NAN = float("nan")


def test_disparity_ramp():
    assert sb.ramp(sb.DISP_RAMP, 0.0).tolist() == [40, 20, 70]
    assert sb.ramp(sb.DISP_RAMP, 1.0).tolist() == [125, 15, 5]
    assert sb.ramp(sb.DISP_RAMP, 7.0).tolist() == [125, 15, 5]
    assert sb.ramp(sb.DISP_RAMP, -1.0).tolist() == [40, 20, 70]
    assert sb.ramp(sb.DISP_RAMP, 0.05).tolist() == [50, 50, 135]  # halfway, rounds half up
    im = sb.disparity_to_rgb(np.array([[0.0, NAN, 10.0]], np.float32), 10.0)
    assert im.tolist() == [[[40, 20, 70], [0, 0, 0], [125, 15, 5]]]
    assert (sb.disparity_to_rgb(np.array([[0.0, NAN, 10.0]], np.float32), 0.0) == im).all()  # auto max


def test_error_bands():
    gt = np.array([[10.0, 10.0, 10.0, NAN, 40.0]], np.float32)
    pr = np.array([[10.0, 10.1, 60.0, 5.0, NAN]], np.float32)
    im = sb.error_to_rgb(pr, gt)
    c = sb.ERR_COLORS
    assert im[0, 0].tolist() == c[0].tolist()
    assert im[0, 1].tolist() == c[0].tolist()
    assert im[0, 2].tolist() == c[9].tolist()
    assert im[0, 3].tolist() == [0, 0, 0]
    assert im[0, 4].tolist() == c[8].tolist()  # NaN prediction: e = gt
    assert sb.error_color(3.0, 10.0).tolist() == c[4].tolist()  # n = 1 is not an outlier
    assert sb.error_color(3.01, 10.0).tolist() == c[5].tolist()


def test_metrics_known_answers():
    gt = np.array([10.0, 10.0, 100.0, 100.0, NAN, 0.0, 50.0], np.float32)
    pr = np.array([10.5, 12.5, 104.0, 96.0, 1.0, 1.0, NAN], np.float32)
    m = sb.evaluate(pr, gt)
    assert m["valid_px"] == 5
    assert abs(m["epe"] - (0.5 + 2.5 + 4 + 4 + 50) / 5) < 1e-12
    assert abs(m["bad1"] - 80) < 1e-9 and abs(m["bad2"] - 80) < 1e-9 and abs(m["bad3"] - 60) < 1e-9
    assert abs(m["d1"] - 20) < 1e-9
    m = sb.evaluate(np.array([11.0, 12.0, 13.0], np.float32), np.array([10.0, 10.0, 10.0], np.float32))
    assert abs(m["bad1"] - 200 / 3) < 1e-9 and abs(m["bad2"] - 100 / 3) < 1e-9 and m["bad3"] == 0


def test_fill_invalid():
    d = np.array(
        [
            [-1, -1, 5, -1, -1, 3, -1],
            [2, -1, -1, -1, -1, -1, -1],
            [-1, -1, -1, -1, -1, -1, -1],
            [7, 1, 4, 4, 4, 4, 9],
        ],
        np.float32,
    )
    f = sb.fill_invalid(d)
    assert f[0].tolist() == [5, 5, 5, 3, 3, 3, 3]
    assert f[1].tolist() == [2] * 7
    assert f[2].tolist() == [0] * 7  # no valid pixel in the row
    assert f[3].tolist() == d[3].tolist()


def test_pfm_scale_sign_only_and_flip():
    a = np.arange(6, dtype="<f4").reshape(2, 3)
    with tempfile.TemporaryDirectory() as t:
        p = os.path.join(t, "x.pfm")
        with open(p, "wb") as f:
            f.write(b"Pf\n3 2\n-0.003922\n")
            f.write(a[::-1].tobytes())  # bottom row first
        b = sb.read_pfm(p)
    assert b.tolist() == a.tolist()


def test_ndisp():
    assert sb.ndisp_for(14.0) == 32
    assert sb.ndisp_for(55.0) == 64
    assert sb.ndisp_for(143.71) == 160


if __name__ == "__main__":
    tests = [v for k, v in sorted(globals().items()) if k.startswith("test_")]
    for t in tests:
        t()
    print(f"{len(tests)} passed, 0 failed")
