"""WhiteboardWipe-v0: gym contract, force-gated erasing, grasp slip, determinism, scenarios, bad input."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lerobot_umift.control.loop import ComplianceLoopConfig
from lerobot_umift.control.safety import SafetyConfig
from lerobot_umift.control.targets import InvalidActionError
from lerobot_umift.features import ACP_ACTION_SLICES, STATE_DIM
from lerobot_umift.geometry import matrix_to_pose9
from lerobot_umift.sim.env import SIM_ADMITTANCE, UmiftEnv, acp_action
from lerobot_umift.sim.experts import WipeExpert, WipeExpertConfig, run_episode
from lerobot_umift.sim.tasks import UnknownNameError
from lerobot_umift.sim.tasks.wipe import (
    ERASE_THRESHOLD_N,
    ERASER_WIDTH_M,
    NARROW_ERASER_WIDTH_M,
    TRAINING_INK,
    WhiteboardWipeTask,
)

SCENARIOS = WhiteboardWipeTask.scenarios


def hold_action(env: UmiftEnv, width_m: float = 0.08) -> np.ndarray:
    pose = env.backend.tcp_pose()
    return acp_action(pose, pose, 3000.0, width_m, 0.0)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_check_env_passes(scenario):
    env = UmiftEnv("WhiteboardWipe-v0", scenario=scenario, observation_height=32, observation_width=32, visualization_height=48,
                   visualization_width=64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded Box warnings are expected (forces, depth)
        check_env(env, skip_render_check=False)
    env.close()


def test_registered_with_time_limit_and_observation_layout():
    env = gym.make("gym_umift/WhiteboardWipe-v0", observation_height=40, observation_width=48)
    assert env.spec.max_episode_steps == WhiteboardWipeTask.max_episode_steps
    obs, info = env.reset(seed=3)
    assert obs["pixels"]["rgb"].shape == (40, 48, 3) and obs["pixels"]["rgb"].dtype == np.uint8
    assert obs["depth"].shape == (40, 48, 1) and obs["depth"].dtype == np.float32
    # millimetres: the wrist camera is 0.2-0.6 m above the table
    assert 50.0 < float(np.median(obs["depth"])) < 700.0
    assert obs["agent_pos"].shape == (STATE_DIM,) and obs["wrench_window"].shape == (32, 12)
    np.testing.assert_allclose(obs["agent_pos"][:9], matrix_to_pose9(env.unwrapped.backend.tcp_pose()), atol=1e-6)
    assert info["is_success"] is False and info["remaining_ink_cm2"] > 1.0
    frame = env.render()
    assert frame.ndim == 3 and frame.dtype == np.uint8
    env.close()


def test_wrench_window_is_the_360hz_stream_at_stride_4(wipe_env):
    wipe_env.reset(seed=0)
    for _ in range(5):
        wipe_env.step(hold_action(wipe_env))
    times, history = wipe_env.backend.wrench_history(125)
    window = wipe_env.wrench_window()
    np.testing.assert_array_equal(window, history[::4].astype(np.float32))
    assert np.diff(times[::4]).mean() == pytest.approx(4 / 360, rel=0.05)


def press_eraser_on_board(env: UmiftEnv, force_n: float, ticks: int = 100) -> float:
    """Put the eraser flat on the drawing and push it down with ``force_n`` (plus its weight); returns ink erased (cm^2)."""
    task = env.task_impl
    data = env.sim.data
    env.reset(seed=0)
    ink_xy = np.argwhere(task.ink)[len(np.argwhere(task.ink)) // 2]
    x = task.texel_dx[tuple(ink_xy)] + task.board_center_xy[0]
    y = task.texel_dy[tuple(ink_xy)] + task.board_center_xy[1]
    q = task.eraser_qpos
    data.qpos[q : q + 7] = [x, y, task.board_surface_z + 0.0005, 1, 0, 0, 0]
    env.sim.forward()
    before = task.remaining_ink_cm2
    data.xfrc_applied[task.eraser_body, 2] = -force_n
    for _ in range(ticks):
        env.backend.wait_for_tick()
    data.xfrc_applied[task.eraser_body] = 0.0
    return before - task.remaining_ink_cm2


def test_force_gating_light_press_erases_nothing_firm_press_erases(wipe_env):
    assert press_eraser_on_board(wipe_env, 0.2 * ERASE_THRESHOLD_N) == 0.0
    assert wipe_env.task_impl.max_press_force_n < ERASE_THRESHOLD_N
    erased = press_eraser_on_board(wipe_env, 2.0 * ERASE_THRESHOLD_N)
    assert erased > 0.3
    assert wipe_env.task_impl.max_press_force_n > ERASE_THRESHOLD_N


def test_erasing_shows_in_the_rendered_image():
    env = UmiftEnv("WhiteboardWipe-v0", visualization_height=120, visualization_width=160)
    env.reset(seed=0)
    with_ink = env.render().astype(int)
    env.task_impl.erased[:] = True
    env.task_impl._texture_version += 1
    wiped = env.render().astype(int)
    assert np.abs(with_ink - wiped).sum(axis=-1).astype(bool).sum() > 20  # ink pixels turned white
    env.close()


def run_expert(env, seed: int, max_steps: int | None = None, infos: list | None = None, **expert_config):
    expert = WipeExpert(WipeExpertConfig(**expert_config) if expert_config else None, seed=seed)
    return run_episode(env, expert, seed=seed, max_steps=max_steps, infos=infos)


def test_expert_wipes_the_board(wipe_env):
    infos = []
    info = run_expert(wipe_env, seed=1, infos=infos)
    assert info["is_success"] and info["remaining_ink_cm2"] < 1.0 and info["wipe_count"] <= 5
    assert info["failure"] == "" and info["stiffness_clamped"] == 0
    assert info["terminated"]  # the env ended it on success, not the step limit
    # the rollout's progress line: the ink and wipes at the end, the hardest press of the episode
    hardest = max(step["press_force_n"] for step in infos)
    assert hardest > ERASE_THRESHOLD_N  # it pressed hard enough to erase
    wipes = f"{info['wipe_count']} wipe" + ("" if info["wipe_count"] == 1 else "s")
    assert WhiteboardWipeTask.progress(infos) == (f"{info['remaining_ink_cm2']:.2f} cm^2 of ink left after {wipes} "
                                                  f"(success: under 1 within 5); pressed at most {hardest:.1f} N")


def test_an_episode_cut_by_the_step_limit_is_named_as_umift_rollout_names_it(wipe_env):
    """sim-discrimination's failure counts use rollout's outcome names (one classifier, sim/outcome.py)."""
    from lerobot_umift.sim.discrimination import Rates

    cut = run_expert(wipe_env, seed=1, max_steps=15)
    assert cut["terminated"] is False and cut["steps"] == 15
    rates = Rates("cut at 15 steps")
    rates.add(cut)
    rates.add({**cut, "failure": "safety_stop", "safety_event": "left CoinFT fy 21 N > 20 N", "terminated": True})
    assert rates.successes == 0 and dict(rates.failures) == {"step_limit": 1, "safety_stop": 1}
    assert "step_limit 1" in rates.line()


def test_weak_grasp_slips_firm_grasp_holds(wipe_env):
    weak = run_expert(wipe_env, seed=1, max_steps=110, grasp_force_range_n=(1.0, 1.0))
    firm = run_expert(wipe_env, seed=1, grasp_force_range_n=(15.0, 15.0))
    assert weak["eraser_slip_m"] > 0.01 and not weak["is_success"]
    assert firm["eraser_slip_m"] < 0.005 and firm["is_success"]


def test_offset_board_height_moves_the_board_and_its_surface(wipe_env):
    wipe_env.reset(seed=0)
    task = wipe_env.task_impl
    body_z, surface_z = float(wipe_env.sim.data.xpos[task.board_body][2]), task.board_surface_z
    task.offset_board_height(-0.003)
    assert float(wipe_env.sim.data.xpos[task.board_body][2]) == pytest.approx(body_z - 0.003, abs=1e-9)
    assert task.board_surface_z == pytest.approx(surface_z - 0.003, abs=1e-12)
    assert task.privileged_state(wipe_env.sim)["board_surface_z_m"] == pytest.approx(surface_z - 0.003, abs=1e-12)


def test_a_board_3_mm_lower_loses_the_stiff_replay_its_press_not_the_compliant_one(wipe_env):
    """SPEC 7's wiping failure of position control: the recorded poses, stiff, press the air over a lowered board."""
    from lerobot_umift.sim.discrimination import record_expert, replay, stiff_actions

    info, actions, poses = record_expert(wipe_env, WipeExpert(seed=0), seed=0)
    assert info["is_success"]
    move = wipe_env.task_impl.offset_board_height
    stiff = replay(wipe_env, 0, stiff_actions(actions, poses), move, -0.003)
    assert not stiff["is_success"] and wipe_env.task_impl.max_press_force_n < ERASE_THRESHOLD_N
    compliant = replay(wipe_env, 0, actions, move, -0.003)
    assert compliant["is_success"] and wipe_env.task_impl.max_press_force_n > 2 * ERASE_THRESHOLD_N


def test_same_seed_same_episode_different_seed_different_episode(wipe_env):
    def rollout(seed):
        obs, _ = wipe_env.reset(seed=seed)
        expert = WipeExpert(seed=7)
        expert.reset(wipe_env)
        states = [obs["agent_pos"]]
        for _ in range(40):
            obs, *_ = wipe_env.step(expert.act(obs))
            states.append(obs["agent_pos"])
        return np.array(states), wipe_env.task_impl.ink.copy()

    a_states, a_ink = rollout(5)
    rollout(6)  # something else in between must not leak into the next episode
    b_states, b_ink = rollout(5)
    np.testing.assert_array_equal(a_states, b_states)
    np.testing.assert_array_equal(a_ink, b_ink)
    _, c_ink = rollout(6)
    assert not np.array_equal(a_ink, c_ink)


def scenario_state(scenario: str, seeds=range(5)) -> list[dict]:
    env = UmiftEnv("WhiteboardWipe-v0", scenario=scenario, cameras=False)
    out = []
    for seed in seeds:
        env.reset(seed=seed)
        state = env.privileged_state()
        model = env.sim.model
        state["felt_width_m"] = 2 * float(model.geom_size[model.geom("eraser_felt").id][1])
        state["ink_color"] = env.task_impl.ink_color.copy()
        out.append(state)
    env.close()
    return out


def test_each_scenario_changes_its_geometry():
    normal = scenario_state("normal")
    board_lift = [s["board_surface_z_m"] - s["table_top_z_m"] for s in normal]
    assert max(board_lift) < 0.025  # training range: riser 0..1 cm + 12 mm board
    board = scenario_state("board_height")
    assert min(s["board_surface_z_m"] - s["table_top_z_m"] for s in board) > max(board_lift) + 0.02
    table = scenario_state("table_height")
    assert max(s["table_top_z_m"] for s in table) < min(s["table_top_z_m"] for s in normal) - 0.03
    narrow = scenario_state("narrow_eraser")
    assert narrow[0]["felt_width_m"] == pytest.approx(NARROW_ERASER_WIDTH_M) == pytest.approx(ERASER_WIDTH_M - 0.007)
    assert narrow[0]["eraser_size_m"][1] == pytest.approx(NARROW_ERASER_WIDTH_M)
    assert normal[0]["felt_width_m"] == pytest.approx(ERASER_WIDTH_M)
    training = {tuple(c) for c in TRAINING_INK}
    assert all(tuple(s["ink_color"]) in training for s in normal)
    assert all(tuple(s["ink_color"]) not in training for s in scenario_state("new_color"))


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(UnknownNameError, match="WhiteboardWipe-v0"):
        UmiftEnv("Wipe-v9", cameras=False)
    with pytest.raises(UnknownNameError, match="narrow_eraser"):
        UmiftEnv("WhiteboardWipe-v0", scenario="tiny_eraser", cameras=False)
    with pytest.raises(UnknownNameError, match="position"):
        UmiftEnv("WhiteboardWipe-v0", action_mode="torque", cameras=False)


def test_bad_actions_raise_and_stiffness_is_clamped_and_counted(wipe_env):
    wipe_env.reset(seed=0)
    action = hold_action(wipe_env)
    with pytest.raises(InvalidActionError, match="NaN"):
        wipe_env.step(np.where(np.arange(21) == 3, np.nan, action))
    with pytest.raises(InvalidActionError, match="shape"):
        wipe_env.step(action[:20])
    with pytest.raises(InvalidActionError, match="needs action_mode='position' \\(lerobot-eval: --env.action_mode=position\\)"):
        wipe_env.step(action[:10])
    stiff = action.copy()
    stiff[ACP_ACTION_SLICES["stiffness"]] = 50_000.0
    _, _, terminated, _, info = wipe_env.step(stiff)
    assert info["stiffness_clamped"] == 1 and not terminated
    _, _, _, _, info = wipe_env.step(stiff)
    assert info["stiffness_clamped"] == 2


def test_position_action_mode_tracks_the_pose():
    env = UmiftEnv("WhiteboardWipe-v0", action_mode="position", cameras=False)
    env.reset(seed=0)
    target = env.backend.tcp_pose()
    target[:3, 3] += [0.02, 0.0, 0.0]
    for _ in range(5):
        _, _, _, _, info = env.step(np.append(matrix_to_pose9(target), 0.06))
    assert np.linalg.norm(env.backend.tcp_pose()[:3, 3] - target[:3, 3]) < 2e-3
    assert env.backend.gripper_width_m() == pytest.approx(0.06, abs=3e-3)
    # A policy acting with the 21-D ACP action (every acp_umift checkpoint, DP included) is told to drop the flag.
    with pytest.raises(InvalidActionError, match="drop --env.action_mode=position"):
        env.step(np.zeros(21))
    with pytest.raises(InvalidActionError, match=r"shape \(10,\), got \(9,\)"):
        env.step(np.zeros(9))
    env.close()


def test_safety_stop_ends_the_episode_with_the_event():
    # a 5 N limit (instead of SPEC 4's 20 N) so pressing the closed pads on the table trips it
    loop = ComplianceLoopConfig(admittance=SIM_ADMITTANCE, safety=SafetyConfig(other_force_limit_n=5.0))
    env = UmiftEnv("WhiteboardWipe-v0", cameras=False, loop_config=loop, keep_loop_safety=True)
    env.reset(seed=0)
    into_table = env.backend.tcp_pose()
    into_table[2, 3] = env.task_impl.table_top_z - 0.05  # stiff target 5 cm into the table
    for _ in range(60):
        _, _, terminated, _, info = env.step(acp_action(into_table, into_table, 3000.0, 0.0, 0.0))
        if terminated:
            break
    assert terminated and info["failure"] == "safety_stop"
    assert "exceeds the 5 N safety limit" in info["safety_event"]
    env.close()


def test_an_episode_after_a_safety_stop_is_the_one_a_fresh_env_gives():
    """A safety stop ends an episode part-way through a policy step; the next seed's episode must not notice."""
    loop = ComplianceLoopConfig(admittance=SIM_ADMITTANCE, safety=SafetyConfig(other_force_limit_n=5.0))  # as above
    stopped, fresh = (UmiftEnv("WhiteboardWipe-v0", cameras=False, loop_config=loop, keep_loop_safety=True) for _ in range(2))
    stopped.reset(seed=0)
    into_table = stopped.backend.tcp_pose()
    into_table[2, 3] = stopped.task_impl.table_top_z - 0.05
    for _ in range(60):
        _, _, terminated, _, info = stopped.step(acp_action(into_table, into_table, 3000.0, 0.0, 0.0))
        if terminated:
            break
    assert info["failure"] == "safety_stop"
    trajectories = []
    for env in (stopped, fresh):
        observation, _ = env.reset(seed=1)
        expert = WipeExpert(seed=1)
        expert.reset(env, seed=1)
        poses = [observation["agent_pos"]]
        for _ in range(15):
            observation, *_ = env.step(expert.act(observation))
            poses.append(observation["agent_pos"])
        trajectories.append(np.array(poses))
        env.close()
    np.testing.assert_array_equal(trajectories[0], trajectories[1])


def test_diverged_physics_ends_the_episode_as_unstable(wipe_env):
    wipe_env.reset(seed=0)
    wipe_env.sim.data.qvel[wipe_env.task_impl.eraser_dof] = 1e6
    _, _, terminated, _, info = wipe_env.step(hold_action(wipe_env))
    assert terminated and info["failure"] == "physics_unstable"
    assert np.isfinite(wipe_env._state_vector()).any()
    with pytest.raises(RuntimeError, match="reset"):
        wipe_env.step(hold_action(wipe_env))
    wipe_env.reset(seed=0)  # recovers


@pytest.mark.slow
def test_expert_solves_normal_in_90_percent_of_50_seeds(wipe_env):
    successes = sum(bool(run_expert(wipe_env, seed=seed)["is_success"]) for seed in range(50))
    assert successes >= 45


def test_sensor_noise_option_adds_coinft_like_noise():
    noisy = UmiftEnv("WhiteboardWipe-v0", cameras=False, sensor_noise=True)
    noisy.reset(seed=0)
    for _ in range(3):
        noisy.step(hold_action(noisy))
    _, history = noisy.backend.wrench_history(200)
    assert history[:, 2].std() == pytest.approx(0.58, rel=0.3)  # SPEC 2: Fz error of the calibrated finger
    noisy.close()


def test_reward_is_erasing_progress_plus_success(wipe_env):
    expert = WipeExpert(seed=2)
    observation, _ = wipe_env.reset(seed=2)
    expert.reset(wipe_env)
    rewards = []
    for _ in range(200):
        observation, reward, terminated, truncated, info = wipe_env.step(expert.act(observation))
        rewards.append(reward)
        if terminated or truncated:
            break
    assert info["is_success"]
    assert all(r >= 0 for r in rewards) and rewards[-1] >= 1.0
    drawn = float(np.count_nonzero(wipe_env.task_impl.ink)) * 0.04
    assert sum(rewards[:-1]) + rewards[-1] - 1.0 == pytest.approx(1.0 - info["remaining_ink_cm2"] / drawn, abs=1e-6)
