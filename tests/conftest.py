import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_chain(rng, n=8, types=None):
    from controller.kinematics.chain import DHChain

    jt = rng.integers(0, 2, n) if types is None else np.asarray(types)
    return DHChain(
        rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-0.2, 0.2, n),
        rng.uniform(-0.2, 0.2, n),
        rng.uniform(-np.pi, np.pi, n),
        jt,
    )


def central_difference(f, x, h=1e-6):
    """Central-difference Jacobian of f: R^m -> R^k at x, shape (k, m)."""
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)
