"""Gymnasium wrappers for the env's motion frames.

`RecordVideo` is gymnasium's, except that with `render_mode="rgb_array_list"` it films every
frame the env returns (the motion of each primitive, a frame every `SgmpEnv.RENDER_EVERY` servo
updates), where gymnasium's keeps only the last frame of each step's list: one frame per
primitive. With any other render mode it is gymnasium's as it is.

    env = RecordVideo(gymnasium.make("sgmp/DoubleBin-v0", render_mode="rgb_array_list"), "videos")
"""

from __future__ import annotations

import numpy as np
from gymnasium import logger
from gymnasium.wrappers import RecordVideo as _GymRecordVideo


class RecordVideo(_GymRecordVideo):
    def _capture_frame(self) -> None:
        assert self.recording, "Cannot capture a frame, recording wasn't started."
        frames = self.env.render()
        if not isinstance(frames, list):
            frames = [frames]
        else:
            self.render_history += frames
        for frame in frames:
            if not isinstance(frame, np.ndarray):
                self.stop_recording()
                logger.warn(f"Recording stopped: render returned {type(frame)}, not an array.")
                return
            self.recorded_frames.append(frame)
