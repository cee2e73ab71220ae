"""The dataset card (README.md at the dataset root): what the force features are and how to read them.

LeRobot has no native force/torque feature; this card is where a user of the dataset learns how
the UMI-FT finger wrenches are stored, in which frames and units, and how to get them back.
"""

from __future__ import annotations

from pathlib import Path

from lerobot_umift.data.wrench_frames import PUBLIC_FRAMES, UMIFT_FRAMES
from lerobot_umift.features import (
    DEPTH_KEY,
    HANDHELD_ACTION_NAMES,
    RGB_KEY,
    STATE_NAMES,
    WRENCH_BLOCK_NAMES,
    WRENCH_SAMPLE_RATE_HZ,
)

CONVERTED_ORIGIN = (
    "Handheld UMI-FT demonstrations (a parallel-jaw gripper with a CoinFT six-axis force/torque sensor in\n"
    "each finger and an iPhone for RGB, LiDAR depth and ARKit pose), converted with `umift convert`\n"
    "(lerobot-umift)."
)

WRENCH_FRAME_TEXT = {
    UMIFT_FRAMES: (
        "as this project mounts the sensors: in the TCP frame (z along the approach, y the grasp\n"
        "  axis with the left finger on +y) the left sensor is turned Rx(+90 deg) and the right Rx(-90 deg), each\n"
        "  z axis pointing at the object, at the pads +-w/2 along y; a squeeze reads negative Fz"
    ),
    PUBLIC_FRAMES: (
        "as the public UMI-FT training pipeline gives them (SPEC 4): left sensor Ry(-90 deg) at\n"
        "  (0.166, -0.081, w/2) m, right sensor ZY Euler (180, 90) deg at (0.166, 0.081, w/2) m, in that\n"
        "  pipeline's tool frame; a squeeze reads negative Fy"
    ),
}

CARD_TEMPLATE = """---
license: apache-2.0
task_categories:
- robotics
tags:
- LeRobot
- umi-ft
- force-torque
- handheld
---

# {repo_id}

{origin} The features are exactly those `lerobot-record --robot.type=umi_ft_handheld`
records, so converted and live-recorded datasets can be mixed.

- Episodes: {episodes}; frames: {frames}; {fps} fps; task: "{task}".
- Force samples kept: {force_samples}; dropped: {dropped}.

## Features

| key | shape | content |
|---|---|---|
| `{rgb}` | ({h}, {w}, 3) video | main iPhone camera, RGB |
| `{depth}` | ({h}, {w}, 1) depth-map video | LiDAR depth, stored from float32 metres (12-bit log-quantised HEVC, about 1 mm error); LeRobot reads it back in millimetres by default (`depth_output_unit`) |
| `observation.state` | ({state_dim},) float32 | 22 state values, then the flattened wrench block (below) |
| `action` | (10,) float32 | the device's own pose and width: {action} |

### `observation.state` (22 + {rows} x 13 values)

1. `tcp.x, tcp.y, tcp.z` (m) and `tcp.r11 .. tcp.r23`: the tool-centre-point pose in the ARKit world
   frame as pose9 (position, then the first two ROWS of the rotation matrix; Gram-Schmidt back to SO(3)).
2. `gripper.width_m`: finger opening (m).
3. `left.fx .. left.tz`, `right.fx .. right.tz`: the newest wrench of each finger at the frame,
   `[fx, fy, fz, tx, ty, tz]` in N and N.m, **each in its own CoinFT sensor frame** (tared at rest).
4. `wrench_block.RR.<column>` for RR = 00..{last_row:02d}: **every** CoinFT sample (about {rate:g} Hz) that
   arrived since the previous frame, oldest first, row-major; columns `{block_columns}`.
   `dt_s` is the sample time relative to the moment the frame was taken (s, <= 0). Unused rows are NaN.
   No sample is repeated between consecutive frames of an episode, and none is lost while each frame
   comes at most two frame periods after the previous one (the block has room for two periods; a later
   frame keeps the newest samples, and a pause of more than three periods starts afresh): the "dropped"
   count above says how many were lost. Concatenating the valid rows of all frames, in frame order, gives
   the full-rate force stream (`lerobot_umift.recording.alignment.unblock` also gives its times).

Read the force stream back:

```python
import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot_umift.features import block_rows_from_names, split_raw_state

ds = LeRobotDataset("{repo_id}", root="...")
rows = block_rows_from_names(ds.features["observation.state"]["names"])
state, blocks = split_raw_state(np.stack([ds[i]["observation.state"].numpy() for i in range(ds.num_frames)]), rows)
valid = ~np.isnan(blocks[..., 0])          # (frames, rows)
wrench_left = blocks[..., 1:7][valid]      # (samples, 6), sensor frame
wrench_right = blocks[..., 7:13][valid]
```

`umift label` turns the block into the 2-D `observation.wrench_window` feature a policy trains on, and
adds the ACP action labels; this raw dataset stays the full-rate record (`--keep-wrench-block` also
copies it into the labelled one as `observation.wrench_block`).

## Frames and conventions

- Wrenches: each finger's CoinFT frame, {wrench_frames}.
  `meta/umift_wrench_frames.json` records which (`"{frames_name}"`), and `umift label` takes its
  sensor-to-TCP transforms from it. Grasp force = mean of the two fingers' compressive grasp-axis force.
- Time: every stream is aligned by its own timestamps (latest sample at or before the frame time), never
  by index; phone timestamps are moved to the laptop clock by the session's phone clock offset.
- Pose: raw sessions give ARKit world_T_camera, mapped to the TCP by the phone mount transform; zarr
  replay buffers give `ts_pose_fb_0`, used as the TCP pose.
"""


def write_dataset_card(root: Path, config, summary, rows: int, wrench_frames: str = UMIFT_FRAMES) -> Path:
    """Write README.md into the dataset folder; ``wrench_frames`` names the wrenches' sensor frames."""
    saved = summary.saved
    text = CARD_TEMPLATE.format(
        wrench_frames=WRENCH_FRAME_TEXT[wrench_frames],
        frames_name=wrench_frames,
        repo_id=config.repo_id,
        origin=config.origin or CONVERTED_ORIGIN,
        episodes=len(saved),
        frames=sum(e.frames for e in saved),
        fps=config.fps,
        task=config.task,
        force_samples=sum(e.force_samples for e in saved),
        dropped=sum(e.dropped_force_samples for e in saved),
        rgb=RGB_KEY,
        depth=DEPTH_KEY,
        h=config.image_height,
        w=config.image_width,
        state_dim=len(STATE_NAMES) + rows * len(WRENCH_BLOCK_NAMES),
        action=", ".join(f"`{n}`" for n in HANDHELD_ACTION_NAMES),
        rows=rows,
        last_row=rows - 1,
        rate=WRENCH_SAMPLE_RATE_HZ,
        block_columns=", ".join(WRENCH_BLOCK_NAMES),
    )
    path = Path(root) / "README.md"
    path.write_text(text)
    return path


def hub_card_kwargs(root: str | Path) -> dict:
    """Keyword arguments for LeRobot's ``push_to_hub`` that keep this card on the Hub.

    LeRobot 0.6.1 uploads the folder (our README.md included), then pushes its own generated card over
    it; its template's ``dataset_description`` carries our card's body (front matter left out: LeRobot
    writes its own), and ``tags`` our tags.
    """
    text = (Path(root) / "README.md").read_text()
    body = text.split("---\n", 2)[2] if text.startswith("---\n") else text
    return {"dataset_description": body.strip(), "tags": ["umi-ft", "force-torque", "handheld"]}
