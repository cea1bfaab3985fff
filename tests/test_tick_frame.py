"""The loop hands its tick callback the frame the tick perceived, and the trial's video draws on that frame: each image
is rendered once, and its overlaid keypoints are the ones detected in it (not the next tick's render)."""

import numpy as np

from coiler.core.types import ControlDecision, ControlTarget, Frame, JointCommand, JointState, Keypoints, MotionStatus, SensorStatus
from coiler.loop import CoilingLoop, LoopConfig, one_arm_grippers

N = 13


class StampRig:
    """Every capture is a new frame whose pixels and timestamp carry a capture counter."""

    def __init__(self):
        self.t, self.frames = 0.0, []

    def reset(self, seed): pass
    arm_count = 1
    def joint_states(self): return (JointState(np.array([0.3, 0.1, 0, 0, 0, 0.0]), np.zeros(6), self.t),)
    def command_arms(self, cmds): return True
    def advance(self, dt_s): self.t += dt_s
    def time_s(self): return self.t

    def capture_views(self):
        frame = Frame(np.full((2, 2, 3), len(self.frames), np.uint8), None, self.t)
        self.frames.append(frame)
        return (frame,)


class FrameSensor:
    """Keypoints computed from the frame (its counter), so a record's keypoints name the frame they came from."""

    def __init__(self): self.seen = []
    def reset(self): pass

    def step(self, frames, gripper_positions_m=None):
        (frame,) = frames
        self.seen.append(frame)
        kp = np.linspace(0, 1, N)[:, None] * np.array([[0.3, 0.1]]) + 1e-4 * float(frame.rgb[0, 0, 0])
        return Keypoints(kp, np.ones(N), SensorStatus.OK, frame.timestamp_s)


class Still:
    history_len = 2
    status = MotionStatus.OK

    def reset(self, target_or_states=None): pass
    def step(self, obs_or_twist):
        if isinstance(obs_or_twist, np.ndarray):
            return (JointCommand(np.array([0.3, 0.1, 0, 0, 0, 0.0]), np.zeros(6)),)
        return ControlDecision(np.zeros(3), "ok")


def test_loop_hands_the_perceived_frame_to_the_tick_callback():
    rig, sensor, still = StampRig(), FrameSensor(), Still()
    target = ControlTarget(np.zeros((N, 2)), np.ones(N), np.zeros(2), 0.6, -np.ones(2), np.ones(2))
    loop = CoilingLoop(rig, sensor, still, still, one_arm_grippers(lambda q: (np.r_[q[:2], 0.0], 0.0)), target, history_len=2,
                       servo_hz=500.0, config=LoopConfig(settle_s=0.0), n_u=3)
    got = []
    result = loop.run(0.5, on_tick=lambda rec, frames: got.append((rec, *frames)))
    assert len(got) == len(result.ticks) == 5
    assert len(rig.frames) == 5  # one render per tick
    for k, (rec, frame) in enumerate(got):
        assert frame is rig.frames[k] and frame is sensor.seen[k]
        assert abs(frame.timestamp_s - rec.time_s) < 1e-9  # the tick grid vs the rig clock: float round-off only
        assert np.allclose(rec.keypoints_m[0], 1e-4 * k)  # the keypoints detected in this very frame


def test_trial_video_draws_each_perceived_frame_once(tmp_path, monkeypatch):
    import coiler.trial as trial
    from coiler.tasks import load_task
    from sim_rig.rig import SimRig

    events = []
    capture = SimRig.capture

    def recording_capture(self):
        frame = capture(self)
        events.append(("capture", frame.rgb))
        return frame

    class RecordingVideo:
        def __init__(self, path, fps, project): pass
        def add(self, rgb, keypoints_m, confidence, target_m, text): events.append(("add", rgb))
        def close(self): pass

    monkeypatch.setattr(SimRig, "capture", recording_capture)
    monkeypatch.setattr(trial, "VideoWriter", RecordingVideo)
    summary = trial.run_trial(load_task("case1"), trial.TrialOptions(controller="fkm", video=True, duration_s=0.3,
                                                                      runs_root=tmp_path))
    first = next(i for i, (kind, _) in enumerate(events) if kind == "add")
    during = events[first - 1:]  # the loop's first capture, then per tick: add, next capture, ...
    kinds = [kind for kind, _ in during]
    assert kinds == ["capture", "add"] * summary["ticks"]
    for (_, captured), (_, drawn) in zip(during[0::2], during[1::2]):
        assert drawn is captured
