"""The Kinect noise model: range gate, z^2 noise, edge dropouts, determinism."""

from __future__ import annotations

import numpy as np

from dia10_avoidance.sim.kinect import KinectNoise


def _plane(z: float, shape=(240, 320)) -> np.ndarray:
    return np.full(shape, z, dtype=np.float32)


def test_noise_grows_with_depth_squared():
    noise = KinectNoise(edge_dropout=0.0)
    rng = np.random.default_rng(0)
    sigmas = {}
    for z in (1.0, 2.0, 3.5):
        out = noise.apply(_plane(z), rng)
        sigmas[z] = float(np.nanstd(out - z))
        assert abs(float(np.nanmean(out)) - z) < 0.002
    for z, s in sigmas.items():
        assert abs(s - noise.noise_coefficient * z**2) < 0.1 * noise.noise_coefficient * z**2


def test_outside_the_range_there_is_no_reading():
    noise = KinectNoise(noise_coefficient=0.0)
    rng = np.random.default_rng(1)
    depth = _plane(2.0)
    depth[:, :50] = 0.5  # too near
    depth[:, 50:100] = 5.0  # too far
    depth[:, 100:110] = np.nan  # no surface
    raw = noise.to_16uc1(depth, rng)
    assert raw.dtype == np.uint16
    assert np.all(raw[:, :110] == 0)
    interior = raw[5:-5, 120:]
    assert np.all(interior == 2000)


def test_depth_edges_drop_out_and_flat_regions_do_not():
    noise = KinectNoise(noise_coefficient=0.0, edge_dropout=1.0)
    depth = _plane(3.0)
    depth[100:140, 100:140] = 1.5  # an object in front of a wall
    out = noise.apply(depth, np.random.default_rng(2))
    assert np.isnan(out[100, 120]) and np.isnan(out[99, 120])  # both sides of the edge
    assert np.isfinite(out[120, 120]) and np.isfinite(out[50, 50])


def test_same_seed_same_frame():
    depth = _plane(2.5)
    depth[50:80, 60:90] = 1.2
    a = KinectNoise().to_16uc1(depth, np.random.default_rng(7))
    b = KinectNoise().to_16uc1(depth, np.random.default_rng(7))
    c = KinectNoise().to_16uc1(depth, np.random.default_rng(8))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
