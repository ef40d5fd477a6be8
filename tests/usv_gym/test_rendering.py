"""Rendering: persistent artists updated in place give the same picture as a fresh figure; the
inset sits off the reference path; violations are shaded; videos play at the control rate."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import usv_gym
from usv_gym.rendering import _CORNERS, Renderer, _runs, inset_corner

ENV_ID = usv_gym.ENV_ID


def _rollout_frames(scenario: str, steps: int, every: int = 1):
    env = gym.make(ENV_ID, scenario=scenario, render_mode="rgb_array", terminate_on_violation=False)
    env.reset(seed=0)
    frames = [env.render()]
    for k in range(steps):
        env.step(np.array([0.3, -0.2], np.float32))
        if (k + 1) % every == 0:
            frames.append(env.render())
    return env, frames


def test_incremental_frame_equals_a_fresh_renderer():
    """The frame after 30 steps drawn incrementally equals the frame a new renderer draws from the
    whole history at once: updating artists in place loses nothing."""
    env, frames = _rollout_frames("paper", 30)
    u = env.unwrapped
    fresh = Renderer(u.scenario, human=False)
    np.testing.assert_array_equal(fresh.draw(u._history, u.scenario), frames[-1])
    fresh.close()
    env.close()


def test_reset_starts_a_new_picture():
    """After a reset the renderer draws the new episode only (same frame as the first episode's start)."""
    env, frames = _rollout_frames("paper", 10)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.render(), frames[0])
    env.close()


@pytest.mark.parametrize("scenario", ["paper", "cybership-lab", "station-keeping"])
def test_inset_is_off_the_reference_path(scenario):
    """No point of the reference path (or the start) lies under the inset's rectangle."""
    env, _ = _rollout_frames(scenario, 1)
    r = env.unwrapped._renderer
    s = env.unwrapped.scenario
    full = s.reference.evaluate(np.linspace(0.0, s.horizon, 2000)).eta[:, :2]
    x0, y0, w, h = _CORNERS[r.inset_corner]
    fx = (full[:, 0] - r.ax_path.get_xlim()[0]) / np.ptp(r.ax_path.get_xlim())
    fy = (full[:, 1] - r.ax_path.get_ylim()[0]) / np.ptp(r.ax_path.get_ylim())
    assert not np.any((fx > x0) & (fx < x0 + w) & (fy > y0) & (fy < y0 + h))
    assert inset_corner(full, r.ax_path.get_xlim(), r.ax_path.get_ylim())[1] == 0
    env.close()


def test_equal_scale_in_x_and_y():
    """One metre is as long in x as in y on the path axes and in the inset (the hull is to scale)."""
    env, _ = _rollout_frames("paper", 1)
    r = env.unwrapped._renderer
    for ax in (r.ax_path, r.inset):
        bb = ax.get_window_extent()
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert bb.width / (x1 - x0) == pytest.approx(bb.height / (y1 - y0), rel=1e-2)
    env.close()


def test_violation_intervals_are_shaded():
    """The shaded spans are the runs of violating steps, each covering the period that ended outside."""
    t = np.array([0.02, 0.04, 0.06, 0.08, 0.10])
    assert _runs(t, np.array([False, True, True, False, True]), 0.02) == [(0.02, 0.06), (0.08, 0.10)]
    assert _runs(t, np.zeros(5, bool), 0.02) == []
    env, frames = _rollout_frames("paper-saturated", 60)  # leaves its band within a second
    r = env.unwrapped._renderer
    assert np.asarray(env.unwrapped._history[-1]["violation"])
    assert all(len(s.get_paths()) >= 1 for s in r.viol_spans)
    env.close()


@pytest.mark.parametrize("dt", [0.02, 0.01, 0.05])
def test_render_fps_is_the_control_rate(dt):
    """metadata['render_fps'] = 1/dt: one frame per control period plays in real time."""
    env = gym.make(ENV_ID, dt=dt, render_mode="rgb_array")
    assert env.metadata["render_fps"] == pytest.approx(1.0 / dt)
    assert env.unwrapped.metadata["render_fps"] == pytest.approx(1.0 / dt)


def test_record_video_writes_a_real_time_mp4(tmp_path):
    """Gymnasium's RecordVideo (the video extra) writes one mp4 of a 1 s episode, at the control rate."""
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    folder = tmp_path / "videos"
    env = RecordVideo(gym.make(ENV_ID, render_mode="rgb_array", horizon=1.0), str(folder), disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(np.zeros(2, np.float32))
        done = term or trunc
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
    assert env.frames_per_sec == 50
