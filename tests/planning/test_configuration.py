"""The planner's candidate configurations are exactly perpendicular with the tip on target."""

from __future__ import annotations

import numpy as np

from flightstack.model import planar as K
from flightstack.model.arm import ee_pose_W
from flightstack.model.so3 import rot_from_rpy
from flightstack.planning.configuration import configurations, level_frame, pitch_for_frozen_arm
from flightstack.planning.pipe import Pipe


def test_candidates_are_perpendicular_with_the_tip_on_target(model):
    ap = K.arm_plane(model)
    pipe = Pipe.from_survey([1.8, 0.0, 1.2], np.pi / 2, 0.1, 0.4, 0.5)  # a sloping pipe
    R0 = level_frame(pipe, 0.0)
    th = np.radians([0.0, 90.0, 200.0])
    n_in = -pipe.outward_normal_W(th)
    tip = pipe.surface_point_W(np.zeros(3), th) + 0.01 * n_in
    c = configurations(
        ap, R0, tip, n_in, np.radians([-6, 0, 6]), np.radians([-8, 8]), np.array([0.5, 2.0])
    )
    for s in range(3):
        for a in range(3):
            for b in range(2):
                for k in range(2):
                    p, R_E = ee_pose_W(
                        model, c["p"][s, a, b, k], c["R"][s, a, b], c["q"][s, a, b, k]
                    )
                    assert np.allclose(p, tip[s], atol=1e-12)
                    assert R_E[:, 2] @ n_in[s] > 1.0 - 1e-12
    q_f = np.array([1.2, 0.4])
    pitch = pitch_for_frozen_arm(ap, R0, n_in, q_f)
    for s in range(3):
        R = R0 @ rot_from_rpy(np.array([0.0, pitch[s], 0.0]))
        assert ee_pose_W(model, np.zeros(3), R, q_f)[1][:, 2] @ n_in[s] > 1.0 - 1e-12
