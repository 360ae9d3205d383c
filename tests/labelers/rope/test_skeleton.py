"""The skeleton graph: the compiled walk against the reference one."""

import numpy as np

from gripflow.labelers.rope.skeleton import build_graph


def test_compiled_graph_equals_the_python_walk():
    """build_graph's compiled walk must give the reference walk's nodes and branches, in order."""
    import cv2
    from skimage.morphology import skeletonize

    from gripflow.labelers.rope.skeleton import _build_graph_python

    rng = np.random.default_rng(3)
    cases = [skeletonize(rng.random((40, 50)) > 0.45) for _ in range(30)]
    ring = np.zeros((30, 30), np.uint8)
    cv2.circle(ring, (15, 15), 9, 1, 1)
    cases += [ring.astype(bool), np.zeros((5, 5), bool), np.eye(6, dtype=bool)]
    for skel in cases:
        a, b = _build_graph_python(skel), build_graph(skel)
        np.testing.assert_allclose(np.array(a.node_rc).reshape(-1, 2), np.array(b.node_rc).reshape(-1, 2))
        assert [(x.a, x.b) for x in a.branches] == [(x.a, x.b) for x in b.branches]
        for x, y in zip(a.branches, b.branches):
            np.testing.assert_array_equal(x.pixels, y.pixels)
