"""Non-convergence on random near-contact poses, per pair class (issue target: rate < 1e-4,
never NaN). The fast variant runs 2000 poses per class; ``-m slow`` runs 10^5."""

import numpy as np
import pytest

from tests.reference.poses import PAIR_CLASSES, kernel_for, make_scene, run


def check(name, n, seed):
    si, sj = PAIR_CLASSES[name]
    scene = make_scene(si, sj, n, seed)
    kernel = kernel_for(si, sj)
    cold = run(kernel, scene)
    assert np.all(np.isfinite(cold["overlap"])) and np.all(np.isfinite(cold["normal"]))
    assert np.all(cold["overlap"] >= 0.0)
    assert np.all(cold["overlap"][cold["touch"]] > 0.0)
    norms = np.linalg.norm(cold["normal"][cold["touch"]], axis=1)
    assert np.allclose(norms, 1.0, atol=1e-12)
    warm = run(kernel, scene, hist=cold["hist"])
    return cold["failures"] + warm["failures"], cold["touch"].mean()


@pytest.mark.parametrize("name", list(PAIR_CLASSES))
def test_no_failures_on_2000_random_poses(name):
    failures, touching = check(name, 2000, seed=7)
    assert failures == 0
    assert 0.01 < touching < 0.95  # the poses exercise both outcomes


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PAIR_CLASSES))
def test_failure_rate_below_1e_4_on_100k_random_poses(name):
    failures, _ = check(name, 100_000, seed=8)
    assert failures <= 20  # 2 x 10^5 solves (cold and warm): rate <= 1e-4
