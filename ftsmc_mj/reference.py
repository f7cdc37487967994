"""Reference trajectories y_d(t) (NED). (Stub: the paper's circle of eq. 34; the
open-testbed issue adds the other kinds here.)"""

from __future__ import annotations

import numpy as np

KINDS = ("circle",)


def path_points(ref, n: int = 721) -> np.ndarray:
    """The reference path as (n, 3) NED points [n, e, 0] (m), for drawing (viewer, figures,
    rerun): one definition, no copies."""
    a = np.linspace(0.0, 2.0 * np.pi, n)
    return np.column_stack([ref.center_n + ref.radius * np.sin(a),
                            ref.center_e + ref.radius * np.cos(a), np.zeros(n)])
