"""BulbInsertion-v0: gym contract, bayonet mechanics (lights only when seated), spring threshold per scenario, safety,
determinism, the rollout's progress line."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lerobot_umift.sim.env import UmiftEnv
from lerobot_umift.sim.experts import BulbExpert, BulbExpertConfig, run_episode
from lerobot_umift.sim.tasks.bulb import (
    BULB_GRASP_AXIS_LIMIT_N,
    CLEAR_COMPRESSION_M,
    LOCK_DEG,
    SCENARIO_GEOMETRY,
    BulbInsertionTask,
    pin_turn_deg,
)

TASK = "BulbInsertion-v0"


@pytest.fixture()
def bulb_env():
    env = UmiftEnv(TASK, cameras=False)
    yield env
    env.close()


def run_expert(env, seed: int, max_steps: int | None = None, infos: list | None = None, **config):
    expert = BulbExpert(BulbExpertConfig(**config) if config else None, seed=seed)
    info = run_episode(env, expert, seed=seed, max_steps=max_steps, infos=infos)
    return info, expert


PROGRESS = re.compile(r"closest ([\d.]+) mm off the socket's axis; within the bore's 1\.5 mm for (\d+) steps?, (\d+) of them "
                      r"with the pins at a slot; (?:the pins at a slot for \d+ steps?, at best ([\d.]+) mm off the axis|the pins never "
                      r"at a slot); turned ([+-]\d+) deg in all; plunger pushed ([\d.]+) of the 3\.5 mm the pins need")


def progress_figures(infos: list) -> tuple[float, int, int, float]:
    """The numbers of the bulb's progress line: closest offset (mm), steps in the bore, of them at a slot, push (mm)."""
    match = PROGRESS.fullmatch(BulbInsertionTask.progress(infos))
    assert match, BulbInsertionTask.progress(infos)
    return float(match[1]), int(match[2]), int(match[3]), float(match[6])


def slot_figures(infos: list) -> tuple[float | None, int]:
    """The rest of the line: the closest offset while the pins were at a slot (mm; None: never there), the turn (deg)."""
    match = PROGRESS.fullmatch(BulbInsertionTask.progress(infos))
    assert match, BulbInsertionTask.progress(infos)
    return (None if match[4] is None else float(match[4])), int(match[5])


@pytest.mark.parametrize("scenario", BulbInsertionTask.scenarios)
def test_check_env_passes(scenario):
    env = UmiftEnv(TASK, scenario=scenario, observation_height=32, observation_width=32, visualization_height=48, visualization_width=64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=False)
    env.close()


def test_safety_uses_the_50_n_grasp_axis_limit(bulb_env):
    safety = bulb_env.loop_config.safety
    assert safety.grasp_axis_limit_n == BULB_GRASP_AXIS_LIMIT_N == 50.0 and safety.other_force_limit_n == 20.0


def test_expert_seats_the_bulb_and_it_lights_in_info_and_render():
    env = UmiftEnv(TASK, observation_height=32, observation_width=32, visualization_height=120, visualization_width=160)
    env.reset(seed=1)
    dark = env.render().astype(int)
    info, expert = run_expert(env, seed=1)
    assert info["is_success"] and info["lit"] and info["failure"] == ""
    assert expert.phase == "release"  # it lit only after the twist, once the push eased off
    assert info["plunger_compression_m"] > 0.0005 and 30.0 < info["pin_angle_deg"] < 50.0
    assert info["bulb_axis_offset_m"] < 0.0015  # seated in the bore (1.5 mm clearance)
    lit = env.render().astype(int)
    task = env.task_impl
    assert env.sim.model.mat_emission[task.glass_material] == 1.0
    # the glowing glass is brighter than the unlit one somewhere in the frame
    assert (lit.sum(axis=-1) - dark.sum(axis=-1)).max() > 100
    env.close()


def _bulb_path(env, seed: int, **config) -> tuple[list[dict], np.ndarray, np.ndarray]:
    """One expert episode: each step's info, the bulb axis's sideways offset from the socket and its height."""
    expert = BulbExpert(BulbExpertConfig(**config), seed=seed)
    env.reset(seed=seed)
    expert.reset(env)
    infos, heights = [], []
    for _ in range(env.task_impl.max_episode_steps):
        _, _, terminated, truncated, info = env.step(expert.act())
        infos.append(info)
        heights.append(env.privileged_state()["world_T_bulb"][2, 3])
        if terminated or truncated:
            break
    return infos, np.array([info["bulb_axis_offset_m"] for info in infos]), np.array(heights)


def test_align_first_lines_the_bulb_up_before_it_comes_down(bulb_env):
    direct_infos, direct_offsets, _ = _bulb_path(bulb_env, seed=3)
    infos, offsets, heights = _bulb_path(bulb_env, seed=3, align_first=True)
    info = infos[-1]
    assert direct_infos[-1]["is_success"] and info["is_success"]
    assert offsets[0] > 0.01  # it starts well beside the socket
    lined_up = int(np.argmax(offsets < 0.002))
    # sideways only: the bulb keeps its height (within 3 mm) until it is over the socket, then comes down
    assert np.ptp(heights[2:lined_up]) < 0.003
    assert heights[lined_up] - heights[-1] > 0.02
    # at 0.02 m/s instead of the carry's 0.1 m/s the sideways move takes more steps than the direct carry's
    assert lined_up > int(np.argmax(direct_offsets < 0.002)) + 5
    # the progress line of a lit episode: in the bore, through the slots, the spring pushed past the clearing travel
    closest_mm, in_bore, at_slot, pushed_mm = progress_figures(infos)
    assert closest_mm == pytest.approx(offsets.min() * 1e3, abs=0.05) and closest_mm < 1.5
    assert in_bore == int((offsets < 0.0015).sum()) and 0 < at_slot <= in_bore
    assert pushed_mm >= CLEAR_COMPRESSION_M * 1e3
    # at a slot within the bore, and turned from 5-50 deg before the slot to the lock's notch
    best_at_slot_mm, turned = slot_figures(infos)
    assert best_at_slot_mm < 1.5
    assert turned == round(info["pin_angle_deg"] - infos[0]["pin_angle_deg"]) and turned > LOCK_DEG


def test_twisting_without_enough_push_stops_at_the_slot_walls(bulb_env):
    info, expert = run_expert(bulb_env, seed=2, max_steps=90, push_force_range_n=(4.0, 4.0))
    assert not info["lit"] and not info["is_success"]
    assert expert.phase in ("twist", "release") and expert.twisted_deg > 20.0  # it tried to turn
    assert abs(info["pin_angle_deg"]) < 12.0  # but the pins stayed in the slots


def test_pushing_misaligned_lands_on_the_collar_and_does_not_light(bulb_env):
    # turn far too slowly to find the slot while pressing with more than the seat force
    infos = []
    info, expert = run_expert(bulb_env, seed=3, max_steps=60, infos=infos, search_force_n=22.0, search_speed_deg_s=1e-6)
    assert expert.phase == "search" and not info["lit"]
    assert info["plunger_compression_m"] < 1e-4 and info["pin_depth_m"] < 0.0015  # pins on the collar top
    # the progress line says so: over the bore, never with the pins at a slot, the plunger untouched
    _, in_bore, at_slot, pushed_mm = progress_figures(infos)
    assert in_bore > 0 and at_slot == 0 and pushed_mm == 0.0
    assert slot_figures(infos) == (None, 0)  # never at a slot, the pins not turned


def test_progress_counts_the_steps_in_the_bore_with_the_pins_at_a_slot():
    def info(offset_mm: float, pin_deg: float, pushed_mm: float = 0.0) -> dict:
        return {"bulb_axis_offset_m": offset_mm / 1e3, "pin_angle_deg": pin_deg, "plunger_compression_m": pushed_mm / 1e3}

    # centred with the pins 35 deg short, then turned through the slot 15 mm off, then centred at the slot and pushed
    infos = [info(30, -35), info(0.8, -35), info(1.2, -30), info(15, 0), info(1.0, 3, 2.0), info(2.0, 3, 4.0)]
    assert BulbInsertionTask.progress(infos) == ("closest 0.8 mm off the socket's axis; within the bore's 1.5 mm for 3 steps, "
                                                 "1 of them with the pins at a slot; the pins at a slot for 3 steps, at best 1.0 mm "
                                                 "off the axis; turned +38 deg in all; plunger pushed 4.0 of the 3.5 mm the pins need")
    assert progress_figures([info(1.0, 6.0)])[2] == 0  # 6 deg off: a 2 mm pin does not fit the 20 deg slot
    assert slot_figures([info(1.0, 6.0)]) == (None, 0)
    assert BulbInsertionTask.progress([]) == ""


def test_pin_turn_counts_through_the_wrap_at_90_deg():
    # the angle from the nearest slot jumps from +90 to -90 as the pins pass midway between the two slots
    assert pin_turn_deg([80.0, 89.0, -89.0, -80.0]) == pytest.approx(20.0)
    assert pin_turn_deg([10.0, 0.0, -10.0]) == pytest.approx(-20.0)
    assert pin_turn_deg([-85.0, 85.0]) == pytest.approx(-10.0)  # backwards across the wrap
    # a full turn and a bit in +yaw, sampled every 30 deg
    angles = [((a + 90.0) % 180.0) - 90.0 for a in np.arange(-40.0, 360.0, 30.0)]
    assert pin_turn_deg(angles) == pytest.approx(390.0)


@pytest.mark.parametrize(("scenario", "push_n", "lights"), [("normal", 17.5, True), ("stiffer_socket", 17.5, False), ("normal", 12.0, False)])
def test_spring_force_threshold_per_scenario(scenario, push_n, lights):
    env = UmiftEnv(TASK, scenario=scenario, cameras=False)
    geometry = SCENARIO_GEOMETRY[scenario]
    stiffness = env.sim.model.jnt_stiffness[env.sim.model.joint("plunger").id]
    assert stiffness * CLEAR_COMPRESSION_M == pytest.approx(geometry.seat_force_n, rel=1e-4)
    info, _ = run_expert(env, seed=4, max_steps=100, push_force_range_n=(push_n, push_n))
    assert info["lit"] is lights
    env.close()


def test_seat_forces_are_15_and_20_n():
    assert SCENARIO_GEOMETRY["normal"].seat_force_n == 15.0
    assert SCENARIO_GEOMETRY["table_height"].seat_force_n == 15.0
    assert SCENARIO_GEOMETRY["stiffer_socket"].seat_force_n == 20.0


def test_same_seed_same_episode_different_seed_different_episode(bulb_env):
    def rollout(seed):
        run_expert(bulb_env, seed=seed, max_steps=30)
        return bulb_env.privileged_state()["world_T_bulb"].copy(), bulb_env.task_impl.socket_yaw

    a, yaw_a = rollout(5)
    b, yaw_b = rollout(5)
    _, yaw_c = rollout(6)
    np.testing.assert_array_equal(a, b)
    assert yaw_a == yaw_b and yaw_a != yaw_c


def test_table_height_scenario_lowers_the_socket():
    normal = UmiftEnv(TASK, cameras=False)
    low = UmiftEnv(TASK, scenario="table_height", cameras=False)
    normal.reset(seed=0)
    low.reset(seed=0)
    assert normal.task_impl.collar_top[2] - low.task_impl.collar_top[2] > 0.035
    normal.close()
    low.close()


@pytest.mark.slow
def test_expert_lights_normal_in_90_percent_of_50_seeds(bulb_env):
    successes = sum(bool(run_expert(bulb_env, seed=seed)[0]["is_success"]) for seed in range(50))
    assert successes >= 45


def test_lerobot_env_factory_with_env_task_runs_the_expert_to_success():
    import lerobot_env_umift  # noqa: F401 - registers --env.type=umift
    from lerobot.envs.factory import make_env, make_env_config

    config = make_env_config("umift", task=TASK, scenario="stiffer_socket", scene="wild_test", observation_height=32, observation_width=32)
    assert config.gym_id == "gym_umift/BulbInsertion-v0" and config.gym_kwargs["scene"] == "wild_test"
    vec = make_env(config, n_envs=1)["umift"][0]
    vec.reset(seed=[2])
    assert vec.envs[0].unwrapped.loop_config.safety.grasp_axis_limit_n == 50.0
    expert = BulbExpert(seed=2)
    expert.reset(vec.envs[0])
    for _ in range(BulbInsertionTask.max_episode_steps):
        _, _, terminated, truncated, info = vec.step(expert.act()[None])
        if terminated[0] or truncated[0]:
            break
    assert bool(np.asarray(info["final_info"]["is_success"])[0]) and bool(np.asarray(info["final_info"]["lit"])[0])
    vec.close()


def test_stiff_position_control_fails_where_the_compliant_expert_lights():
    from lerobot_umift.sim.discrimination import bulb_rates

    expert, stiff_loop, compliant_replay, _ = bulb_rates(range(2))
    assert expert.successes == 2 and compliant_replay.successes == 2
    assert stiff_loop.successes == 0 and sum(stiff_loop.failures.values()) == 2
