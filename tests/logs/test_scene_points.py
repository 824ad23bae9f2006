"""The log's /scene reference line encoded in one numpy pass (issue 25, item 3): the same bytes
as the per-point protobuf encoding it replaces, zeros, negative zeros and non-finite values included."""

import numpy as np

from planquad.logs import foxglove


def per_point(path):
    return b"".join(foxglove._message(5, foxglove._xyz(X, 0.0, Z)) for X, Z in np.asarray(path).tolist())


def test_path_points_are_the_per_point_encoding():
    rng = np.random.default_rng(25)
    special = np.array([0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan, 5e-324, 1e308])
    paths = [rng.normal(size=(2000, 2)), np.zeros((3, 2)), np.empty((0, 2)),
             rng.choice(special, size=(500, 2)),
             np.stack([np.cos(np.linspace(0, 6.3, 2000)), np.sin(np.linspace(0, 6.3, 2000))], axis=1)]
    for path in paths:
        assert foxglove._path_points(path) == per_point(path)
    assert foxglove._path_points(np.asfortranarray(paths[0])) == per_point(paths[0])
