"""``--expert-setting NAME=VALUE``: parsed by the field's type, checked by the config, wrong names list the right ones."""

from __future__ import annotations

import pytest

from lerobot_umift.sim.experts import EXPERTS, BulbExpertConfig, SkewerExpertConfig, WipeExpertConfig
from lerobot_umift.sim.experts.settings import ExpertSettingError, expert_config_with, parse_settings


def test_values_take_the_type_of_the_field_default():
    config = expert_config_with(
        BulbExpertConfig,
        {"align_first": "true", "align_speed_m_s": "0.015", "grasp_force_range_n": "20,24", "stiff": "off"},
    )
    assert config.align_first is True and config.stiff is False
    assert config.align_speed_m_s == 0.015 and config.grasp_force_range_n == (20.0, 24.0)
    assert config.search_force_n == BulbExpertConfig().search_force_n  # the rest keep their defaults


def test_a_field_that_defaults_to_none_takes_its_annotated_type():
    assert expert_config_with(SkewerExpertConfig, {"grasp_force_override_n": "0"}).grasp_force_override_n == 0.0
    assert expert_config_with(SkewerExpertConfig, {"grasp_force_override_n": "None"}).grasp_force_override_n is None
    with pytest.raises(ExpertSettingError, match=r"grasp_force_override_n=soft: expected float \(the default is None\)"):
        expert_config_with(SkewerExpertConfig, {"grasp_force_override_n": "soft"})
    with pytest.raises(ExpertSettingError, match="must be >= 0 or None"):
        expert_config_with(SkewerExpertConfig, {"grasp_force_override_n": "-1"})


def test_no_settings_is_the_default_config_of_every_task():
    for task, expert_class in EXPERTS.items():
        assert expert_config_with(expert_class.config_class, {}, task) == expert_class().config


def test_an_unknown_name_lists_the_settings_the_expert_has():
    with pytest.raises(ExpertSettingError, match=r"no setting align_frist; its settings are: .*align_first"):
        expert_config_with(BulbExpertConfig, {"align_frist": "true"}, "BulbInsertion-v0")
    with pytest.raises(ExpertSettingError, match="SkewerZucchini-v0 expert has no setting align_first"):
        expert_config_with(SkewerExpertConfig, {"align_first": "true"}, "SkewerZucchini-v0")


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"align_first": "maybe"}, "align_first=maybe: expected bool"),
        ({"align_speed_m_s": "fast"}, "align_speed_m_s=fast: expected float"),
        ({"grasp_force_range_n": "20"}, "grasp_force_range_n=20: expected float,float"),
        ({"align_speed_m_s": "nan"}, "align_speed_m_s=nan: expected float"),
        ({"grasp_force_range_n": "20,inf"}, "grasp_force_range_n=20,inf: expected float,float"),
        ({"align_speed_m_s": "0"}, "align_speed_m_s must be positive"),  # the config's own range check
        ({"push_force_range_n": "26,23"}, "push_force_range_n must be"),
    ],
)
def test_a_bad_value_names_the_setting(settings, message):
    with pytest.raises(ExpertSettingError, match=message):
        expert_config_with(BulbExpertConfig, settings)


def test_pairs_need_an_equals_sign_and_a_name_once():
    assert parse_settings(["align_first=true", " stiff = 0 "]) == {"align_first": "true", "stiff": "0"}
    with pytest.raises(ExpertSettingError, match="write NAME=VALUE"):
        parse_settings(["align_first"])
    with pytest.raises(ExpertSettingError, match="given twice"):
        parse_settings(["stiff=1", "stiff=0"])


@pytest.mark.parametrize(
    ("config_class", "settings", "message"),
    [
        (WipeExpertConfig, {"press_force_range_n": "12,8"}, r"WipeExpertConfig.press_force_range_n must be \(low, high\) with 0 <= low <= high"),
        (WipeExpertConfig, {"speed_range_m_s": "0,0.1"}, "speed_range_m_s must be positive speeds"),
        (WipeExpertConfig, {"hover_m": "-0.01"}, "hover_m must be positive"),
        (SkewerExpertConfig, {"push_speed_m_s": "0"}, "push_speed_m_s must be positive"),
        (SkewerExpertConfig, {"aim_error_m": "-0.001"}, "aim_error_m must be >= 0"),
    ],
)
def test_every_expert_checks_its_ranges(config_class, settings, message):
    with pytest.raises(ExpertSettingError, match=message):
        expert_config_with(config_class, settings)


def test_a_skewer_push_margin_may_be_negative_but_ordered():
    assert expert_config_with(SkewerExpertConfig, {"push_margin_range_n": "-3,-1"}).push_margin_range_n == (-3.0, -1.0)
    with pytest.raises(ExpertSettingError, match=r"push_margin_range_n must be \(low, high\) with -inf <= low <= high"):
        expert_config_with(SkewerExpertConfig, {"push_margin_range_n": "2,1"})
