"""acp_umift on CPU with tiny random models: training signal, inference contract, variants, save/load."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from acp_helpers import HORIZON, make_batch, policy_features, tiny_config

from lerobot_umift import features as F


def _policy(variant="acp", action_dim=F.ACP_ACTION_DIM, **overrides):
    from lerobot_policy_acp_umift import AcpUmiftPolicy

    torch.manual_seed(0)
    return AcpUmiftPolicy(tiny_config(variant, action_dim, **overrides))


def _observation(batch, step=-1):
    return {k: v[:, step] for k, v in batch.items() if k.startswith("observation.")}


@pytest.mark.parametrize("variant", ["acp", "dp_force", "dp"])
def test_every_parameter_is_optimised_and_receives_a_gradient(variant):
    policy = _policy(variant)
    policy.train()
    loss, info = policy.forward(make_batch())
    assert torch.isfinite(loss) and info["loss"] == pytest.approx(loss.item())
    loss.backward()
    assert [name for name, p in policy.model.named_parameters() if p.grad is None] == []
    # Outside the backbones every gradient is non-zero (timm zero-initialises the last norm of each
    # resnet block, so some backbone gradients start at exactly zero by design).
    backbone = {id(p) for p in policy.model.backbone_parameters()}
    zero = [n for n, p in policy.model.named_parameters() if id(p) not in backbone and not torch.any(p.grad != 0)]
    assert zero == []
    groups = policy.get_optim_params()
    in_groups = [id(p) for group in groups for p in group["params"]]
    assert sorted(in_groups) == sorted(id(p) for p in policy.model.parameters())  # each exactly once
    # The weight average is never optimised.
    assert not any(p.requires_grad for p in policy.ema_model.parameters())
    assert not {id(p) for p in policy.ema_model.parameters()} & set(in_groups)
    assert len(set(in_groups)) == len(in_groups)
    assert groups[1]["lr"] == policy.config.optimizer_backbone_lr
    # The modules the public code forgot to optimise are there.
    optimised = set(in_groups)
    for module in [policy.model.fusion, policy.model.obs_proj] + (
        [policy.model.force_encoders] if variant != "dp" else []
    ):
        assert all(id(p) in optimised for p in module.parameters())
    assert (variant != "dp") == hasattr(policy.model, "force_encoders")


@pytest.mark.parametrize("prediction_type", ["epsilon", "sample"])
def test_loss_decreases_on_a_fixed_batch(prediction_type):
    policy = _policy(prediction_type=prediction_type)
    policy.train()
    batch = make_batch(batch_size=4)
    optimizer = torch.optim.Adam([p for g in policy.get_optim_params() for p in g["params"]], lr=1e-3)
    losses = []
    for _ in range(40):
        torch.manual_seed(1)  # same noise, timesteps and augmentation each step: the change is the learning
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < 0.7 * losses[0], losses
    assert np.mean(losses[-5:]) < np.mean(losses[:5])


def test_reference_loss_weight_weighs_the_reference_dimensions_in_a_weighted_mean():
    """loss(w) = (w * S_ref + S_other) / (9 w + n_other): two weights fix both sums, a third must agree."""
    batch = make_batch(batch_size=4)

    def loss_at(weight):
        policy = _policy(prediction_type="sample", use_ema=False, reference_loss_weight=weight)  # the same init each time
        policy.train()
        torch.manual_seed(3)  # the same noise, timesteps and augmentation for every weight
        with torch.no_grad():
            return policy.forward(batch)[0].item()

    n_ref, n_other = 9, F.ACP_ACTION_DIM - 9
    sums = [loss_at(1.0) * (n_ref + n_other), loss_at(4.0) * (4 * n_ref + n_other)]
    s_ref, s_other = np.linalg.solve([[1, 1], [4, 1]], sums)
    assert s_ref > 0 and s_other > 0
    assert loss_at(10.0) == pytest.approx((10 * s_ref + s_other) / (10 * n_ref + n_other), rel=1e-4)
    assert loss_at(10.0) != pytest.approx(loss_at(1.0), rel=1e-3)  # the weight changes the loss


def test_per_sample_losses_for_lerobot_sample_weighting():
    """``forward(batch, reduction="none")`` (what ``lerobot-train --sample_weighting`` calls) gives one loss per
    sample: changing one sample's actions, or padding its last steps, moves its loss alone."""
    policy = _policy(use_ema=False, do_mask_loss_for_padding=True)
    policy.eval()  # no random crop: a sample's loss depends on that sample and the seeded noise only
    batch = make_batch(batch_size=3)
    batch["action_is_pad"] = torch.zeros(3, HORIZON, dtype=torch.bool)

    def losses(batch, reduction="none"):
        torch.manual_seed(5)
        with torch.no_grad():
            return policy.forward(batch, reduction=reduction)

    per_sample, info = losses(batch)
    assert per_sample.shape == (3,) and info["loss"] == pytest.approx(per_sample.mean().item())
    assert losses(batch, "mean")[0].item() == pytest.approx(per_sample.mean().item(), rel=1e-5)

    moved = {**batch, "action": batch["action"].clone()}
    moved["action"][1, 2:, 18] += 500.0  # sample 1's stiffness labels
    changed = losses(moved)[0]
    assert changed[1] != pytest.approx(per_sample[1].item(), rel=1e-3)
    torch.testing.assert_close(changed[[0, 2]], per_sample[[0, 2]])

    padded = {**batch, "action_is_pad": batch["action_is_pad"].clone()}
    padded["action_is_pad"][1, 2:] = True  # sample 1 averages over its 2 real steps; the others are unchanged
    with_padding = losses(padded)[0]
    torch.testing.assert_close(with_padding[[0, 2]], per_sample[[0, 2]])
    assert with_padding[1] != pytest.approx(per_sample[1].item(), rel=1e-3)
    with pytest.raises(ValueError, match="must be 'mean' or 'none'"):
        policy.forward(batch, reduction="sum")


@pytest.mark.parametrize("encoding", ["pose", "spring_force"])
def test_sample_prediction_denoises_to_the_fitted_chunk(encoding):
    """With the clean chunk as target, a policy fitted to one batch generates that batch's executed actions."""
    policy = _policy(prediction_type="sample", use_ema=False, virtual_target_encoding=encoding)
    batch = make_batch(batch_size=2)
    optimizer = torch.optim.Adam([p for g in policy.get_optim_params() for p in g["params"]], lr=2e-3)
    policy.train()
    for step in range(100):
        torch.manual_seed(step)
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    policy.eval()
    config = policy.config
    start = config.n_obs_steps - 1 + config.action_lead_steps
    truth = batch["action"][:, start : start + config.n_action_steps]
    with torch.no_grad():
        generated = policy.model.generate_actions(batch)
    error_m = (generated[..., :3] - truth[..., :3]).norm(dim=-1).mean()
    spread_m = (truth[..., :3] - truth[..., :3].mean(dim=(0, 1))).norm(dim=-1).mean()
    assert error_m < 0.5 * spread_m, (float(error_m), float(spread_m))
    if encoding == "spring_force":
        from lerobot_policy_acp_umift.pose_ops import spring_force_n

        # The commanded spring force k * (virtual - reference) is fitted too. (Under "pose" it is not:
        # millimetres of error in each of the two positions times k up to 3000 N/m gave 116 N of
        # error against a 17 N spread on this batch.)
        force, true_force = spring_force_n(generated), spring_force_n(truth)
        force_error = (force - true_force).norm(dim=-1).mean()
        force_spread = (true_force - true_force.mean(dim=(0, 1))).norm(dim=-1).mean()
        assert force_error < 0.5 * force_spread, (float(force_error), float(force_spread))


def test_select_action_shape_and_action_queue():
    policy = _policy()
    policy.eval()
    batch = make_batch(batch_size=3)
    n = policy.config.n_action_steps
    queue_lengths = []
    for _ in range(2 * n + 1):
        action = policy.select_action(_observation(batch))
        assert action.shape == (3, F.ACP_ACTION_DIM)
        queue_lengths.append(len(policy._queues["action"]))
    # A chunk of n actions is planned, then consumed one per call, then re-planned.
    assert queue_lengths == [n - 1 - i % n for i in range(2 * n + 1)]
    policy.reset()
    assert len(policy._queues["action"]) == 0


def test_select_action_refuses_cameras_of_another_size_than_the_training_images():
    import torch.nn.functional as functional

    policy = _policy()
    policy.eval()
    observation = _observation(make_batch(batch_size=1))
    trained = policy.config.input_features[F.RGB_KEY].shape[-1]
    larger = dict(observation)
    for key in (F.RGB_KEY, F.DEPTH_KEY):
        larger[key] = functional.interpolate(observation[key], size=(2 * trained, 2 * trained))
    with pytest.raises(ValueError, match=f"--env.observation_height={trained} --env.observation_width={trained}"):
        policy.select_action(larger)
    policy.accepts_other_image_sizes = True  # umift rollout --image-size: asked for, so it acts
    assert policy.select_action(larger).shape == (1, F.ACP_ACTION_DIM)


def test_select_action_says_once_when_asked_for_a_task_it_was_not_trained_on(caplog):
    policy = _policy()
    policy.eval()
    policy.config.dataset_tasks = ["Grasp the eraser and wipe the drawing off the whiteboard."]
    observation = _observation(make_batch(batch_size=1))
    with caplog.at_level("WARNING", logger="lerobot_policy_acp_umift.modeling_acp_umift"):
        policy.select_action({**observation, "task": policy.config.dataset_tasks})
        assert not caplog.records
        for _ in range(3):
            policy.select_action({**observation, "task": ["Skewer the zucchini."]})
    warned = [r.getMessage() for r in caplog.records]
    assert len(warned) == 1 and "is asked for ['Skewer the zucchini.']" in warned[0]


def test_select_action_returns_the_chunk_in_order_and_in_absolute_poses():
    policy = _policy()
    policy.eval()
    first_frame = _observation(make_batch(batch_size=2), 0)
    noise = torch.randn(2, HORIZON, 21, generator=torch.Generator().manual_seed(3))
    # On the first call the observation history is filled with copies of the first frame.
    history = {k: torch.stack([v, v], dim=1) for k, v in first_frame.items()}
    chunk = policy.predict_action_chunk(history, noise=noise)
    assert chunk.shape == (2, policy.config.n_action_steps, 21)
    steps = [policy.select_action(first_frame, noise=noise) for _ in range(policy.config.n_action_steps)]
    torch.testing.assert_close(torch.stack(steps, dim=1), chunk)
    # Rotation rows of every output pose are orthonormal (Gram-Schmidt on the way out).
    for rows in (chunk[..., 3:9], chunk[..., 12:18]):
        r1, r2 = rows[..., :3], rows[..., 3:]
        torch.testing.assert_close(r1.norm(dim=-1), torch.ones_like(r1[..., 0]), atol=1e-5, rtol=0)
        torch.testing.assert_close((r1 * r2).sum(-1), torch.zeros_like(r1[..., 0]), atol=1e-5, rtol=0)
    assert torch.all((chunk[..., 18] >= 200) & (chunk[..., 18] <= 3000))


def test_executed_actions_start_after_the_current_frame():
    """The chunk's slot for the current frame (its recorded pose, already reached) is skipped by default."""
    batch = _observation(make_batch(batch_size=2), 0)
    history = {k: torch.stack([v, v], dim=1) for k, v in batch.items()}
    noise = torch.randn(2, HORIZON, 21, generator=torch.Generator().manual_seed(5))
    chunks = {}
    for lead in (0, 1):
        policy = _policy(action_lead_steps=lead)
        policy.eval()
        chunks[lead] = policy.predict_action_chunk(history, noise=noise)
    assert _policy().config.action_lead_steps == 1
    torch.testing.assert_close(chunks[1][:, :-1], chunks[0][:, 1:])
    assert not torch.allclose(chunks[1], chunks[0])


def test_actions_follow_the_robot_when_the_whole_scene_moves():
    """Poses are relative to the current TCP pose: moving every pose by one base-frame transform moves the output with it."""
    from lerobot_policy_acp_umift.pose_ops import matrix_to_pose9, pose9_to_matrix

    policy = _policy()
    policy.eval()
    batch = {k: v for k, v in make_batch(batch_size=2).items() if k.startswith("observation.")}
    noise = torch.randn(2, HORIZON, 21, generator=torch.Generator().manual_seed(5))
    out = policy.predict_action_chunk(batch, noise=noise)
    angle = 0.7
    moved_T_world = torch.eye(4)
    moved_T_world[:2, :2] = torch.tensor([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved_T_world[:3, 3] = torch.tensor([0.2, -0.1, 0.05])
    moved = dict(batch)
    state = batch["observation.state"].clone()
    state[..., :9] = matrix_to_pose9(moved_T_world @ pose9_to_matrix(state[..., :9]))
    moved["observation.state"] = state
    out_moved = policy.predict_action_chunk(moved, noise=noise)
    for s in (slice(0, 9), slice(9, 18)):
        expected = matrix_to_pose9(moved_T_world @ pose9_to_matrix(out[..., s]))
        torch.testing.assert_close(out_moved[..., s], expected, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(out_moved[..., 18:], out[..., 18:], atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize(("variant", "action_dim"), [("dp_force", 21), ("dp", 21), ("dp", 10)])
def test_baselines_emit_a_valid_stiff_21d_action(variant, action_dim):
    policy = _policy(variant, action_dim)
    loss, _ = policy.forward(make_batch(action_dim=action_dim))
    assert torch.isfinite(loss)
    policy.eval()
    action = policy.select_action(_observation(make_batch(action_dim=action_dim)))
    assert action.shape == (2, 21)
    torch.testing.assert_close(action[:, 9:18], action[:, 0:9])  # virtual = reference
    torch.testing.assert_close(action[:, 18], torch.full((2,), policy.config.stiff_n_per_m))
    if variant == "dp":
        assert torch.all(action[:, 20] == 0)
        assert F.WRENCH_WINDOW_KEY not in policy._queues


@pytest.mark.parametrize("encoding", ["pose", "spring_force"])
def test_save_load_round_trip_gives_identical_actions(tmp_path, encoding):
    from lerobot_policy_acp_umift import AcpUmiftPolicy, make_acp_umift_pre_post_processors

    policy = _policy(virtual_target_encoding=encoding)
    policy.set_action_bounds(np.linspace(-1, 0, 21), np.linspace(0.5, 3000, 21))
    policy.eval()
    stats = {F.WRENCH_WINDOW_KEY: {"mean": np.full(12, 0.5), "std": np.full(12, 2.0)}}
    pre, post = make_acp_umift_pre_post_processors(policy.config, dataset_stats=stats)
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    loaded = AcpUmiftPolicy.from_pretrained(tmp_path)
    loaded.eval()
    assert loaded.config.virtual_target_encoding == encoding
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action

    pre_loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    post_loaded = PolicyProcessorPipeline.from_pretrained(
        tmp_path,
        config_filename="policy_postprocessor.json",
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
    )
    obs = _observation(make_batch(seed=4))
    noise = torch.randn(2, HORIZON, 21, generator=torch.Generator().manual_seed(9))
    a = post(policy.select_action(pre(dict(obs)), noise=noise))
    b = post_loaded(loaded.select_action(pre_loaded(dict(obs)), noise=noise))
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    torch.testing.assert_close(loaded.model.action_normalizer.high, policy.model.action_normalizer.high)
    # The wrench window was normalised with the saved statistics.
    normalised = pre_loaded(dict(obs))[F.WRENCH_WINDOW_KEY]
    torch.testing.assert_close(normalised, (obs[F.WRENCH_WINDOW_KEY] - 0.5) / 2.0, atol=1e-6, rtol=1e-6)
    assert [s.__class__.__name__ for s in pre_loaded.steps] == [
        "RenameObservationsProcessorStep",
        "AddBatchDimensionProcessorStep",
        "DeviceProcessorStep",
        "NormalizerProcessorStep",
    ]


def test_depth_is_clipped_at_half_a_metre_in_the_dataset_unit():
    policy = _policy()
    depth_mm = torch.tensor([0.0, 250.0, 500.0, 3000.0]).view(4, 1, 1, 1).expand(4, 1, 2, 2)
    image = policy.model.depth_to_image(depth_mm)
    assert image.shape == (4, 3, 2, 2)
    torch.testing.assert_close(image[:, 0, 0, 0], torch.tensor([0.0, 0.5, 1.0, 1.0]))
    metres = _policy(depth_unit="m").model.depth_to_image(depth_mm / 1000.0)
    torch.testing.assert_close(metres, image)


def test_augmentation_only_in_training():
    policy = _policy()
    encoder = policy.model.rgb_encoder
    images = torch.rand(3, 3, 32, 32)
    encoder.eval()
    torch.testing.assert_close(encoder.crop_resize(images), encoder.crop_resize(images))
    encoder.train()
    torch.manual_seed(0)
    crops = [encoder.crop_resize(images) for _ in range(4)]
    assert any(not torch.equal(crops[0], c) for c in crops[1:])
    assert crops[0].shape == (3, 3, 32, 32)
    # the probes ask for either crop whatever the mode: random=True crops at random in eval, False centres in training
    centred = encoder.eval().crop_resize(images)
    torch.testing.assert_close(encoder.train().crop_resize(images, random=False), centred)
    encoder.eval()
    assert any(not torch.equal(encoder.crop_resize(images, random=True), centred) for _ in range(4))
    torch.testing.assert_close(encoder.encode_cropped(centred), encoder(images))


def test_causal_force_encoder_ignores_the_future():
    from lerobot_policy_acp_umift.modeling_acp_umift import CausalForceEncoder

    torch.manual_seed(0)
    encoder = CausalForceEncoder((16, 32, 64, 128), 8)
    window = torch.randn(1, 64, 6)
    changed = window.clone()
    changed[:, 40:] += 1.0
    # Outputs before sample 40 are unchanged; the token (latest output) changes.
    early = encoder.net(window.transpose(1, 2))[..., 0]
    torch.testing.assert_close(early, encoder.net(changed.transpose(1, 2))[..., 0])
    assert not torch.allclose(encoder(window), encoder(changed))
    assert encoder(torch.randn(5, 32, 6)).shape == (5, 8)


def test_mismatched_features_fail_at_construction():
    from lerobot_policy_acp_umift import AcpUmiftConfig, AcpUmiftPolicy

    inputs, outputs = policy_features(image=32, depth_image=24)
    config = AcpUmiftConfig(input_features=inputs, output_features=outputs, device="cpu", vision_backbone="resnet18", pretrained_backbone=False)
    with pytest.raises(ValueError, match="same H, W"):
        AcpUmiftPolicy(config)
    inputs, outputs = policy_features()
    inputs.pop(F.WRENCH_WINDOW_KEY)
    config = AcpUmiftConfig(input_features=inputs, output_features=outputs, device="cpu")
    with pytest.raises(ValueError, match=r"observation\.wrench_window.*umift label"):
        config.validate_features()
    inputs, outputs = policy_features(action_dim=10)
    with pytest.raises(ValueError, match="umift label"):
        AcpUmiftConfig(input_features=inputs, output_features=outputs, variant="acp").validate_features()
    # Loaded to evaluate: the 10-D action comes from the env's flag, not from the dataset.
    loaded = AcpUmiftConfig(input_features=inputs, output_features=outputs, variant="acp")
    loaded.pretrained_path = "outputs/train/checkpoints/last/pretrained_model"
    with pytest.raises(ValueError, match="drop --env.action_mode=position"):
        loaded.validate_features()
    for variant in ("acp", "dp"):  # labelling cannot add depth: the error says where it comes from
        inputs, outputs = policy_features()
        inputs.pop(F.DEPTH_KEY)
        with pytest.raises(ValueError, match=r"reads RGB-D in every variant.*umift sim-record") as refused:
            AcpUmiftConfig(input_features=inputs, output_features=outputs, variant=variant).validate_features()
        assert "label it" not in str(refused.value)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"variant": "dp_mic"}, "variant"), ({"horizon": 10}, "horizon"), ({"depth_unit": "cm"}, "depth_unit"),
     ({"n_action_steps": 30}, "n_action_steps"), ({"num_inference_steps": 0}, "num_inference_steps"),
     ({"action_lead_steps": -1}, "action_lead_steps"), ({"n_action_steps": 19}, "action_lead_steps"),
     ({"drop_n_last_frames": -1}, "drop_n_last_frames"), ({"vision_pool": "max"}, "vision_pool"),
     ({"spatial_softmax_keypoints": 0}, "spatial_softmax_keypoints"), ({"optimizer_backbone_lr": 0.0}, "optimizer_backbone_lr"),
     ({"virtual_target_encoding": "offset"}, "virtual_target_encoding"),
     ({"reference_loss_weight": 0.0}, "reference_loss_weight"), ({"image_feature_norm": "layer"}, "image_feature_norm")],
)
def test_bad_config_names_the_field(kwargs, field):
    from lerobot_policy_acp_umift import AcpUmiftConfig

    with pytest.raises(ValueError, match=field):
        AcpUmiftConfig(**kwargs)


def test_a_random_init_backbone_learns_at_the_main_rate_unless_told():
    """3e-5 is for fine-tuning pretrained CLIP; a random-init backbone at that rate barely trains."""
    from lerobot_policy_acp_umift import AcpUmiftConfig

    assert AcpUmiftConfig().optimizer_backbone_lr == 3e-5
    assert AcpUmiftConfig(pretrained_backbone=False, optimizer_lr=1e-3).optimizer_backbone_lr == 1e-3
    assert AcpUmiftConfig(pretrained_backbone=False, optimizer_backbone_lr=2e-5).optimizer_backbone_lr == 2e-5
    policy = _policy()  # the tiny config: random init
    assert policy.get_optim_params()[1]["lr"] == policy.config.optimizer_lr


def test_discovered_by_lerobot_factory():
    from lerobot.policies.factory import get_policy_class, make_policy_config
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    cls = get_policy_class("acp_umift")
    assert cls.__name__ == "AcpUmiftPolicy" and cls.name == "acp_umift"
    config = make_policy_config("acp_umift", variant="dp")
    assert config.type == "acp_umift" and config.variant == "dp"
    from lerobot.policies.factory import make_pre_post_processors

    inputs, outputs = policy_features()
    config.input_features, config.output_features = inputs, outputs
    pre, post = make_pre_post_processors(config, dataset_stats=None)
    assert pre.name == "policy_preprocessor" and post.name == "policy_postprocessor"


def test_bf16_autocast_keeps_poses_in_full_precision():
    policy = _policy()
    policy.eval()
    batch = {k: v for k, v in make_batch(batch_size=2).items() if k.startswith("observation.")}
    noise = torch.randn(2, HORIZON, 21, generator=torch.Generator().manual_seed(2))
    fp32 = policy.predict_action_chunk(batch, noise=noise)
    policy.config.use_amp = True
    with torch.autocast("cpu", dtype=torch.bfloat16):  # as lerobot-eval wraps select_action with use_amp
        bf16 = policy.predict_action_chunk(batch, noise=noise)
    assert bf16.dtype == torch.float32
    rows = bf16[..., 3:9]
    torch.testing.assert_close(rows[..., :3].norm(dim=-1), torch.ones(2, 4), atol=1e-6, rtol=0)
    # Only the encoders ran in bf16: the chunk differs a little, not by the bf16 rounding of absolute poses.
    assert float((bf16[..., :3] - fp32[..., :3]).abs().max()) < 0.05
    loss, _ = policy.forward(make_batch())
    assert torch.isfinite(loss)


@pytest.mark.parametrize("variant", ["acp", "dp_force", "dp"])
def test_every_variant_output_is_a_valid_controller_target(variant):
    """The env and the robot turn select_action's output into targets with the one shared function."""
    from lerobot_umift.control.targets import action_to_targets

    policy = _policy(variant)
    policy.eval()
    action = policy.select_action(_observation(make_batch(batch_size=2)))
    for row in action.numpy():
        targets = action_to_targets(row)  # no clamping: out-of-range stiffness would raise
        assert not targets.stiffness_clamped
        assert np.all(np.linalg.eigvalsh(targets.stiffness_world) > 0)
        if variant != "acp":
            np.testing.assert_allclose(targets.world_T_virtual, targets.world_T_reference, atol=1e-6)


def test_ema_schedule_warms_up_and_is_capped():
    from lerobot_policy_acp_umift.ema import EmaSchedule

    schedule = EmaSchedule(power=0.75, max_decay=0.999)
    decays = [schedule.decay(step) for step in (0, 1, 100, 1000, 10**7)]
    assert decays[0] == 0.0
    assert decays[1] == pytest.approx(1 - 2**-0.75)
    assert decays[2] == pytest.approx(1 - 101**-0.75)
    assert decays[1] < decays[2] < decays[3] < decays[4] == 0.999
    with pytest.raises(ValueError, match="decay bounds"):
        EmaSchedule(max_decay=1.0)
    with pytest.raises(ValueError, match="--policy.ema_power"):
        tiny_config(ema_power=0.0)


def test_ema_follows_the_trained_weights_and_is_what_acts_and_is_saved(tmp_path):
    from lerobot_policy_acp_umift import AcpUmiftPolicy

    policy = _policy()
    policy.train()
    optimizer = torch.optim.Adam([p for g in policy.get_optim_params() for p in g["params"]], lr=1e-2)
    start = {k: v.clone() for k, v in policy.ema_model.state_dict().items()}
    for _ in range(3):
        loss, _ = policy.forward(make_batch(batch_size=2))
        optimizer.zero_grad()
        loss.backward()
        before = {k: v.clone() for k, v in policy.ema_model.named_parameters()}
        optimizer.step()
        policy.update()
        decay = policy.config.ema_schedule.decay(policy.ema_updates)
        trained = dict(policy.model.named_parameters())
        for name, average in policy.ema_model.named_parameters():
            torch.testing.assert_close(average, decay * before[name] + (1 - decay) * trained[name].detach())
    name = "unet.final_conv.1.weight"
    moved = policy.ema_model.state_dict()[name]
    assert not torch.equal(moved, start[name]) and not torch.equal(moved, policy.model.state_dict()[name])

    # The average acts, and the checkpoint holds the average as its only weights.
    policy.eval()
    obs = {k: v for k, v in make_batch(seed=4).items() if k.startswith("observation.")}  # both observation steps
    noise = torch.randn(2, HORIZON, 21, generator=torch.Generator().manual_seed(9))
    acted = policy.predict_action_chunk(obs, noise=noise)
    torch.testing.assert_close(acted, policy.ema_model.generate_actions(obs, noise=noise))
    assert not torch.allclose(acted, policy.model.generate_actions(obs, noise=noise))
    policy.save_pretrained(tmp_path)
    from safetensors.torch import load_file

    saved = load_file(tmp_path / "model.safetensors")
    assert all(k.startswith("model.") for k in saved)
    torch.testing.assert_close(saved["model." + name], moved)
    loaded = AcpUmiftPolicy.from_pretrained(tmp_path)
    torch.testing.assert_close(loaded.predict_action_chunk(obs, noise=noise), acted)
    torch.testing.assert_close(loaded.model.state_dict()[name], moved)
    # Resumed, the average's warm-up goes on from its 3 updates (decay 0.65 next), not from 0 (0.41).
    assert loaded.ema_updates == 3
    loaded.train()
    before = {k: v.clone() for k, v in loaded.ema_model.named_parameters()}
    with torch.no_grad():
        for parameter in loaded.model.parameters():
            parameter.add_(0.01)
    loaded.update()
    decay = loaded.config.ema_schedule.decay(4)
    assert decay > 0.6
    trained = dict(loaded.model.named_parameters())
    for key in (name, "obs_proj.weight"):
        torch.testing.assert_close(loaded.ema_model.state_dict()[key], decay * before[key] + (1 - decay) * trained[key].detach())


def test_a_training_checkpoint_resumes_the_trained_weights_not_the_average(tmp_path):
    """lerobot-train --resume=true loads ``checkpoints/<step>/pretrained_model``: the weights it optimises
    must be the ones it was optimising, while the model that acts (and is pushed) holds the average."""
    from safetensors.torch import load_file

    from lerobot_policy_acp_umift import AcpUmiftPolicy

    policy = _policy()
    with torch.no_grad():  # the weights drift away from their average, as training makes them
        for parameter in policy.model.parameters():
            parameter.add_(0.05)
    policy.update()
    name = "unet.final_conv.1.weight"
    trained, average = policy.model.state_dict()[name].clone(), policy.ema_model.state_dict()[name].clone()
    assert not torch.allclose(trained, average)

    checkpoint = tmp_path / "checkpoints" / "000010" / "pretrained_model"
    policy.save_pretrained(checkpoint)
    torch.testing.assert_close(load_file(checkpoint / "model.safetensors")["model." + name], average)
    resumed = AcpUmiftPolicy.from_pretrained(checkpoint)
    torch.testing.assert_close(resumed.model.state_dict()[name], trained)
    torch.testing.assert_close(resumed.ema_model.state_dict()[name], average)
    assert resumed.ema_updates == 1
    # through lerobot-train's ``last`` link too
    (tmp_path / "checkpoints" / "last").symlink_to("000010")
    via_last = AcpUmiftPolicy.from_pretrained(tmp_path / "checkpoints" / "last" / "pretrained_model")
    torch.testing.assert_close(via_last.model.state_dict()[name], trained)

    # a pretrained_model outside a checkpoint (pushed, copied) holds the average alone, and loads it into both
    policy.save_pretrained(tmp_path / "release")
    assert not (tmp_path / "training_state").exists()
    released = AcpUmiftPolicy.from_pretrained(tmp_path / "release")
    torch.testing.assert_close(released.model.state_dict()[name], average)
    torch.testing.assert_close(released.ema_model.state_dict()[name], average)


def test_without_ema_the_trained_weights_act():
    policy = _policy(use_ema=False)
    assert policy.ema_model is None and policy.acting_model is policy.model
    policy.update()  # a no-op
    assert policy.ema_updates == 0



def _blob_images(n: int, size: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Grey images with one Gaussian blob each, and the blob centres (x, y) as fractions of the side."""
    centre = torch.rand(n, 2, generator=generator) * 0.7 + 0.15
    yy, xx = torch.meshgrid(torch.linspace(0, 1, size), torch.linspace(0, 1, size), indexing="ij")
    d2 = (xx[None] - centre[:, 0, None, None]) ** 2 + (yy[None] - centre[:, 1, None, None]) ** 2
    return torch.exp(-d2 / (2 * 0.05**2))[:, None].expand(-1, 3, -1, -1).contiguous(), centre


def test_spatial_softmax_encoder_learns_where_an_object_is():
    """A small random-init conv stage read by the soft-argmax locates a blob to a few % of the image
    in 150 steps; the pooled vector of the same network stays at chance (about 0.17) that long."""
    from lerobot_policy_acp_umift.modeling_acp_umift import ImageEncoder

    torch.manual_seed(0)
    config = tiny_config(vision_backbone="test_convnext", vision_pool="spatial_softmax", vision_feature_stage=1, crop_ratio=1.0)
    encoder = ImageEncoder(config)
    assert encoder.feature_dim == 2 * config.spatial_softmax_keypoints
    head = torch.nn.Linear(encoder.feature_dim, 2)
    optimizer = torch.optim.Adam(list(encoder.parameters()) + list(head.parameters()), lr=3e-3)
    generator = torch.Generator().manual_seed(0)
    for _ in range(150):
        images, centre = _blob_images(32, config.image_size, generator)
        loss = ((head(encoder(images)) - centre) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    encoder.eval()
    images, centre = _blob_images(64, config.image_size, torch.Generator().manual_seed(1))
    with torch.no_grad():
        keypoints = encoder.keypoints(encoder.backbone((images - encoder.mean) / encoder.std)[-1])
        error = (head(encoder(images)) - centre).abs().mean().item()
    assert keypoints.abs().max() <= 1.0  # soft-argmax coordinates live on the [-1, 1] image grid
    assert error < 0.05, error


def _saved_and_loaded_acts_alike(policy, path):
    """Save ``policy`` to ``path``, load it back, assert both act alike on one batch; the loaded policy."""
    from lerobot_policy_acp_umift import AcpUmiftPolicy

    policy.eval()
    observation = _observation(make_batch(seed=3))
    noise = torch.randn(2, HORIZON, 21, generator=torch.Generator().manual_seed(9))
    before = policy.select_action(dict(observation), noise=noise)
    policy.save_pretrained(path)
    loaded = AcpUmiftPolicy.from_pretrained(path)
    loaded.eval()
    torch.testing.assert_close(loaded.select_action(dict(observation), noise=noise), before, rtol=0, atol=0)
    return loaded


def test_spatial_softmax_policy_trains_every_module_and_round_trips(tmp_path):
    policy = _policy(vision_backbone="test_convnext", vision_pool="spatial_softmax", vision_feature_stage=1)
    policy.train()
    loss, _ = policy.forward(make_batch())
    loss.backward()
    for encoder in (policy.model.rgb_encoder, policy.model.depth_encoder):
        assert encoder.keypoints.nets.weight.grad.abs().sum() > 0
    assert [name for name, p in policy.model.named_parameters() if p.grad is None] == []
    loaded = _saved_and_loaded_acts_alike(policy, tmp_path)
    assert loaded.config.vision_pool == "spatial_softmax"


def test_batch_feature_norm_gives_keypoints_that_barely_move_unit_spread():
    """A small object moving a few pixels moves near-flat soft-argmax keypoints by little; ``batch``
    standardises each feature over the batch in training and over its running statistics after."""
    from lerobot_policy_acp_umift.modeling_acp_umift import ImageEncoder

    def scenes(generator):  # a bright static disc (the held bulb) and a faint small dot that moves
        images, _ = _blob_images(64, 32, generator)
        still, _ = _blob_images(1, 32, torch.Generator().manual_seed(5))
        return 0.9 * still + 0.1 * images

    spreads = {}
    for norm in ("none", "batch"):
        torch.manual_seed(0)
        encoder = ImageEncoder(tiny_config(vision_backbone="test_convnext", vision_pool="spatial_softmax",
                                           vision_feature_stage=1, crop_ratio=1.0, image_feature_norm=norm))
        encoder.train()
        generator = torch.Generator().manual_seed(0)
        with torch.no_grad():
            for _ in range(200):  # running statistics settle (momentum 0.1)
                encoder(scenes(generator))
            encoder.eval()
            spreads[norm] = encoder(scenes(torch.Generator().manual_seed(1))).std(0)
    assert spreads["none"].median() < 0.01, spreads["none"]  # the keypoints hardly move from scene to scene
    assert spreads["batch"].median() == pytest.approx(1.0, abs=0.2)
    encoder.train()
    with pytest.raises(ValueError, match="--batch_size"):  # one image has no spread to standardise
        encoder(scenes(torch.Generator().manual_seed(2))[:1])
    encoder.eval()
    assert encoder(scenes(torch.Generator().manual_seed(2))[:1]).shape == (1, encoder.feature_dim)  # acting: one is fine


def test_batch_feature_norm_statistics_act_and_round_trip(tmp_path):
    """The running statistics are what the averaged model acts with and what a checkpoint keeps."""
    policy = _policy(vision_backbone="test_convnext", vision_pool="spatial_softmax", vision_feature_stage=1,
                     image_feature_norm="batch")
    policy.train()
    optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-3)
    for seed in range(3):
        loss, _ = policy.forward(make_batch(seed=seed))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        policy.update()
    trained = policy.model.rgb_encoder.feature_norm.running_mean
    assert trained.abs().sum() > 0
    torch.testing.assert_close(policy.acting_model.rgb_encoder.feature_norm.running_mean, trained, rtol=0, atol=0)
    loaded = _saved_and_loaded_acts_alike(policy, tmp_path)
    torch.testing.assert_close(loaded.acting_model.rgb_encoder.feature_norm.running_mean, trained, rtol=0, atol=0)


def test_a_backbone_without_feature_maps_names_the_flag():
    from lerobot_policy_acp_umift import AcpUmiftPolicy

    with pytest.raises(RuntimeError, match="vision_pool"):
        AcpUmiftPolicy(tiny_config(vision_backbone="no_such_backbone", vision_pool="spatial_softmax"))


def test_past_poses_enter_the_conditioning_on_the_unit_scale():
    """A centimetre step must weigh like the image features: the past poses are min-max normalised
    with the dataset's bounds before they join the conditioning (raw, 0.01 m was ignored)."""
    from lerobot_policy_acp_umift.pose_ops import relative_pose9

    policy = _policy()
    policy.eval()
    model = policy.model
    bounds = np.zeros((2, 18))
    bounds[0, :3], bounds[1, :3] = -0.01, 0.01  # past step within +-1 cm
    bounds[:, 3:9] = bounds[:, 12:18] = [1, 0, 0, 0, 1, 0]
    model.pose_history_normalizer.set_bounds(bounds[0], bounds[1])
    batch = make_batch(seed=2)
    with torch.no_grad():
        conditioning, world_T_current = model.global_conditioning(dict(batch))
        raw = relative_pose9(world_T_current, batch["observation.state"][..., :9].float()).flatten(1)
    tail = conditioning[:, -18:]
    torch.testing.assert_close(tail, model.pose_history_normalizer.normalize(raw))
    torch.testing.assert_close(tail[:, :3], raw[:, :3] / 0.01)


def test_a_checkpoint_from_before_the_pose_normaliser_loads_with_raw_poses_and_a_broken_one_fails(tmp_path):
    from safetensors.torch import load_file, save_file

    from lerobot_policy_acp_umift import AcpUmiftPolicy
    from lerobot_policy_acp_umift.pose_ops import relative_pose9

    policy = _policy()
    policy.save_pretrained(tmp_path)
    weights_file = tmp_path / "model.safetensors"
    weights = load_file(weights_file)
    save_file({k: v for k, v in weights.items() if "pose_history_normalizer" not in k}, weights_file)
    loaded = AcpUmiftPolicy.from_pretrained(tmp_path)
    batch = make_batch(seed=6)
    with torch.no_grad():
        conditioning, world_T_current = loaded.model.global_conditioning(dict(batch))
    raw = relative_pose9(world_T_current, batch["observation.state"][..., :9].float()).flatten(1)
    torch.testing.assert_close(conditioning[:, -18:], raw)

    save_file({k: v for k, v in weights.items() if k != "model.obs_proj.weight"}, weights_file)
    with pytest.raises(RuntimeError, match=r"does not match.*obs_proj"):
        AcpUmiftPolicy.from_pretrained(tmp_path)


def test_processors_reloaded_as_lerobot_train_resumes_leave_the_state_in_physical_units(tmp_path):
    """``lerobot-train --resume=true`` reloads the normaliser with every feature and the config's norm map.

    The pose in observation.state must still reach the model raw (it is made relative inside), and
    the wrench window must still be normalised with the saved statistics.
    """
    from lerobot.processor import PolicyProcessorPipeline

    from lerobot_policy_acp_umift import make_acp_umift_pre_post_processors

    policy = _policy()
    stats = {
        F.WRENCH_WINDOW_KEY: {"mean": np.full(12, 0.5), "std": np.full(12, 2.0)},
        "observation.state": {"mean": np.full(F.STATE_DIM, 3.0), "std": np.full(F.STATE_DIM, 7.0)},
        "action": {"mean": np.full(21, 1.0), "std": np.full(21, 5.0)},
    }
    pre, _ = make_acp_umift_pre_post_processors(policy.config, dataset_stats=stats)
    pre.save_pretrained(tmp_path)
    config = policy.config
    resumed = PolicyProcessorPipeline.from_pretrained(
        tmp_path,
        config_filename="policy_preprocessor.json",
        overrides={  # what lerobot_train passes on resume
            "device_processor": {"device": "cpu"},
            "normalizer_processor": {
                "features": {**config.input_features, **config.output_features},
                "norm_map": config.normalization_mapping,
            },
            "rename_observations_processor": {"rename_map": {}},
        },
    )
    obs = _observation(make_batch(seed=4))
    out = resumed(dict(obs))
    torch.testing.assert_close(out["observation.state"], obs["observation.state"], rtol=0, atol=0)
    torch.testing.assert_close(out[F.WRENCH_WINDOW_KEY], (obs[F.WRENCH_WINDOW_KEY] - 0.5) / 2.0, atol=1e-6, rtol=1e-6)


def test_processors_reloaded_as_lerobot_train_fine_tunes_leave_the_state_in_physical_units(tmp_path):
    """``lerobot-train --policy.path=CKPT`` (no resume) also hands the normaliser every dataset statistic.

    With the state's statistics present, only the norm map can keep the pose raw: the wrench window is
    typed ENV and standardised with the new dataset's statistics, observation.state is left alone.
    """
    from lerobot.processor import PolicyProcessorPipeline

    from lerobot_policy_acp_umift import make_acp_umift_pre_post_processors

    policy = _policy()
    config = policy.config
    assert config.input_features[F.WRENCH_WINDOW_KEY].type.name == "ENV"
    saved = {F.WRENCH_WINDOW_KEY: {"mean": np.full(12, 0.5), "std": np.full(12, 2.0)}}
    pre, _ = make_acp_umift_pre_post_processors(config, dataset_stats=saved)
    pre.save_pretrained(tmp_path)
    new_dataset_stats = {
        F.WRENCH_WINDOW_KEY: {"mean": np.full(12, -1.0), "std": np.full(12, 4.0)},
        "observation.state": {"mean": np.full(F.STATE_DIM, 3.0), "std": np.full(F.STATE_DIM, 7.0)},
        "action": {"mean": np.full(21, 1.0), "std": np.full(21, 5.0)},
    }
    fine_tuned = PolicyProcessorPipeline.from_pretrained(
        tmp_path,
        config_filename="policy_preprocessor.json",
        overrides={  # what lerobot_train passes with --policy.path and no --resume
            "device_processor": {"device": "cpu"},
            "normalizer_processor": {
                "features": {**config.input_features, **config.output_features},
                "norm_map": config.normalization_mapping,
                "stats": new_dataset_stats,
            },
            "rename_observations_processor": {"rename_map": {}},
        },
    )
    obs = _observation(make_batch(seed=5))
    out = fine_tuned(dict(obs))
    torch.testing.assert_close(out["observation.state"], obs["observation.state"], rtol=0, atol=0)
    torch.testing.assert_close(out[F.WRENCH_WINDOW_KEY], (obs[F.WRENCH_WINDOW_KEY] + 1.0) / 4.0, atol=1e-6, rtol=1e-6)


def test_a_config_saved_with_the_wrench_window_as_state_standardises_it_as_env(tmp_path):
    """Checkpoints written before the ENV typing keep their behaviour when loaded or resumed."""
    import json

    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.types import NormalizationMode

    policy = _policy()
    policy.config.save_pretrained(tmp_path)
    path = tmp_path / "config.json"
    saved = json.loads(path.read_text())
    saved["normalization_mapping"] = {"VISUAL": "IDENTITY", "STATE": "MEAN_STD", "ACTION": "IDENTITY"}
    saved["input_features"][F.WRENCH_WINDOW_KEY]["type"] = "STATE"
    path.write_text(json.dumps(saved))
    config = PreTrainedConfig.from_pretrained(tmp_path)
    assert config.normalization_mapping["STATE"] is NormalizationMode.IDENTITY
    assert config.normalization_mapping["ENV"] is NormalizationMode.MEAN_STD
    config.validate_features()
    assert config.input_features[F.WRENCH_WINDOW_KEY].type.name == "ENV"


def test_a_checkpoint_with_a_pretrained_backbone_loads_offline_without_fetching_it(tmp_path, monkeypatch):
    """The checkpoint holds the backbone's weights: loading it (eval, deploy, fine-tune) must not download them."""
    import json

    import timm

    from lerobot_policy_acp_umift import AcpUmiftPolicy

    policy = _policy()
    policy.save_pretrained(tmp_path)
    saved = json.loads((tmp_path / "config.json").read_text())
    saved["pretrained_backbone"] = True  # as a paper-size training from the CLIP weights saves it
    (tmp_path / "config.json").write_text(json.dumps(saved))
    create_model, asked = timm.create_model, []

    def offline_timm(name, pretrained=False, **kwargs):
        asked.append(pretrained)
        if pretrained:
            raise OSError("offline: the pretrained weights cannot be downloaded")
        return create_model(name, pretrained=False, **kwargs)

    monkeypatch.setattr(timm, "create_model", offline_timm)
    loaded = AcpUmiftPolicy.from_pretrained(tmp_path)
    assert asked and not any(asked)
    for name, weight in policy.model.state_dict().items():
        torch.testing.assert_close(loaded.model.state_dict()[name], weight, rtol=0, atol=0)
    # A new policy from that config still starts from the pretrained weights, and says how to go offline.
    with pytest.raises(RuntimeError, match="pass --policy.pretrained_backbone=false"):
        AcpUmiftPolicy(loaded.config)


def test_depth_in_the_wrong_unit_is_refused_naming_the_flag():
    model = _policy().model
    in_mm = torch.full((2, 1, 8, 8), 350.0)
    in_mm[0, 0, 0, 0] = 1200.0
    image = model.depth_to_image(in_mm)
    assert float(image.min()) == pytest.approx(0.7) and float(image.max()) == 1.0  # 0.35 m of a 0.5 m clip
    assert float(model.depth_to_image(torch.zeros(1, 1, 8, 8)).max()) == 0.0  # a missing depth map stays blank
    with pytest.raises(ValueError, match=r"arrives in m\. Set --policy.depth_unit=m\b"):
        model.depth_to_image(in_mm / 1000.0)
    metres = _policy(depth_unit="m").model
    torch.testing.assert_close(metres.depth_to_image(in_mm / 1000.0), image)
    with pytest.raises(ValueError, match=r"arrives in mm\. Set --policy.depth_unit=mm\b"):
        metres.depth_to_image(in_mm)
