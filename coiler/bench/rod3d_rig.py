"""The rod3d predictor against the two-arm rig (`coiler bench rod3d --rig-ticks K`): evaluation only.

The rig (seed, nominal fiber) is reset; each 0.1 s tick draws a 12-D twist (Gaussian, std 3 cm/s and 0.3 rad/s per
axis × ``scale``, AR(1) over ticks with ``correlation`` (0: white; 0.8: a smooth, MPC-like command), plus a pull back to the reset poses so the arms stay in reach and the span below the fiber length),
drives both TCPs along it with 500 Hz servo setpoints, and compares the predicted marker displacement over the tick
(predictor fed the rig's true keypoints — plus Gaussian noise of ``noise_m`` per coordinate, a stand-in for
perception — and TCP poses at the tick's start) with the true one.
With ``settle_ticks`` > 0 the tools are then held still for that many ticks before the next one, so each prediction
starts from a settled fiber (this separates the model's error from the rig fiber's slow creep after a motion).
Figures (mm, over inner markers and ticks): the predictor's mean / median error, and two references: predicting no
motion, and the ends' displacements interpolated linearly along the fiber (a kinematic guess).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from coiler.dual_rig_motion import arm_servo_command


def compare_with_rig(pred, fiber, ticks: int, seed: int, scale: float, correlation: float = 0.0, noise_m: float = 0.0,
                     settle_ticks: int = 0) -> dict:
    from sim_rig.dual import DualArmRig

    rng = np.random.default_rng(seed)
    noise_rng = np.random.default_rng(seed + 1)
    errs, zero, lin = [], [], []
    refused = 0
    with DualArmRig.from_names(fiber) as rig:
        rig.reset(seed)
        dt_servo = 1.0 / rig.robots.arms[0].servo_hz
        per_tick = int(round(pred.dt_s / dt_servo))
        home = [arm.tcp_transform() for arm in rig.arms]
        pred.reset()
        x_prev = rig.truth().keypoints_m + noise_m * noise_rng.normal(size=(fiber.n_markers, 3))
        noise = np.zeros(12)
        for _ in range(ticks):
            x0 = rig.truth().keypoints_m.copy()
            seen = x0 + noise_m * noise_rng.normal(size=x0.shape)
            poses = rig.tcp_poses()
            tcp = [arm.tcp_transform() for arm in rig.arms]
            u = np.zeros(12)
            fresh = rng.normal(size=12)
            noise = correlation * noise + np.sqrt(1.0 - correlation**2) * fresh
            for i in range(2):
                back_p = home[i][:3, 3] - tcp[i][:3, 3]
                back_r = Rotation.from_matrix(home[i][:3, :3] @ tcp[i][:3, :3].T).as_rotvec()
                u[6 * i:6 * i + 3] = scale * 0.03 * noise[6 * i:6 * i + 3] + 2.0 * back_p
                u[6 * i + 3:6 * i + 6] = scale * 0.3 * noise[6 * i + 3:6 * i + 6] + 2.0 * back_r
            for k in range(1, per_tick + 1):
                t = k * dt_servo
                targets = [(tcp[i][:3, 3] + t * u[6 * i:6 * i + 3],
                            Rotation.from_rotvec(t * u[6 * i + 3:6 * i + 6]).as_matrix() @ tcp[i][:3, :3]) for i in range(2)]
                cmds = [arm_servo_command(arm, s.positions_rad, tp, tr, dt_servo)
                        for arm, s, (tp, tr) in zip(rig.arms, rig.joint_states(), targets)]
                refused += 0 if rig.command_arms(cmds) else 1
                rig.advance(dt_servo)
            x1 = rig.truth().keypoints_m
            true_d = x1 - x0
            pred_d = pred.predict(np.stack([x_prev, seen]), u, gripper_poses=poses) * pred.dt_s
            x_prev = seen
            s = np.linspace(0.0, 1.0, len(x0))[:, None]
            lin_d = (1.0 - s) * true_d[0] + s * true_d[-1]
            inner = slice(1, -1)
            errs.append(np.linalg.norm(pred_d - true_d, axis=1)[inner])
            zero.append(np.linalg.norm(true_d, axis=1)[inner])
            lin.append(np.linalg.norm(lin_d - true_d, axis=1)[inner])
            for _ in range(settle_ticks):  # both tools held still: the fiber settles before the next prediction
                held = [arm.tcp_transform() for arm in rig.arms]
                for _ in range(per_tick):
                    cmds = [arm_servo_command(arm, s.positions_rad, h[:3, 3], h[:3, :3], dt_servo)
                            for arm, s, h in zip(rig.arms, rig.joint_states(), held)]
                    refused += 0 if rig.command_arms(cmds) else 1
                    rig.advance(dt_servo)
                x_prev = rig.truth().keypoints_m + noise_m * noise_rng.normal(size=(fiber.n_markers, 3))
    e, z, li = (1e3 * np.concatenate(a) for a in (errs, zero, lin))
    return {
        "rig_ticks": ticks,
        "rig_twist_correlation": correlation,
        "rig_keypoint_noise_mm": 1e3 * noise_m,
        "rig_settle_ticks": settle_ticks,
        "rig_error_mm_mean": round(float(e.mean()), 3),
        "rig_error_mm_median": round(float(np.median(e)), 3),
        "rig_error_mm_p95": round(float(np.percentile(e, 95)), 3),
        "rig_zero_motion_error_mm_mean": round(float(z.mean()), 3),
        "rig_linear_interpolation_error_mm_mean": round(float(li.mean()), 3),
        "rig_refused_commands": refused,
    }
