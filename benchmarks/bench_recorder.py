"""Recorder throughput: a replayed 2 x 360 Hz force + 60 Hz RGB + 30 Hz depth stream, faster than real time,
recorded through FrameAssembler into a LeRobotDataset. Prints samples recorded, dropped and the achieved speed.

The replay thread releases each sample when the replay clock (``speed`` x wall time) passes its
timestamp, exactly as the live readers push them; the recorder loop ticks at ``fps`` on the replay
clock, assembles the frame at the current replay time (as ``HandheldDevice.capture`` does) and adds
it to the dataset. A sample is dropped if it is in no frame's block.

    .venv/bin/python benchmarks/bench_recorder.py [--duration-s 10] [--speed 3] [--fps 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from offline_workdir import offline_workdir  # benchmarks/ is the script's folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=10.0, help="length of the replayed session (s of recording)")
    parser.add_argument("--speed", type=float, default=3.0, help="replay speed (x real time)")
    parser.add_argument("--fps", type=int, default=10, help="dataset frame rate")
    parser.add_argument("--image-writer-threads", type=int, default=2, help="LeRobot image writer threads")
    args = parser.parse_args()

    workdir = offline_workdir("recorder")

    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.feature_utils import build_dataset_frame

    from lerobot_umift.data.dataset_features import handheld_dataset_features
    from lerobot_umift.recording.alignment import unblock
    from lerobot_umift.recording.assembler import AssemblerConfig, FrameAssembler, action_of, observation_of
    from lerobot_umift.recording.replay import ReplaySource
    from lerobot_umift.recording.synthetic import synthetic_session

    session = synthetic_session(duration_s=args.duration_s, image_size=(240, 320))
    features = handheld_dataset_features(args.fps, 240, 320)
    dataset = LeRobotDataset.create(
        "local/bench_recorder", args.fps, root=workdir / "dataset", robot_type="umi_ft_handheld", features=features,
        image_writer_threads=args.image_writer_threads,
    )
    assembler = FrameAssembler(AssemblerConfig(fps=float(args.fps)))
    replay = ReplaySource(session, assembler, speed=args.speed, loop=False)
    period_wall_s = 1.0 / args.fps / args.speed

    replay.start()
    wall_start = time.perf_counter()
    time.sleep(period_wall_s * 1.5)  # one frame of history, every stream started
    while replay.now() < session.start_s + 1.0 / args.fps:
        time.sleep(0.001)
    frame_times, blocks, late = [], [], 0
    next_tick = time.perf_counter()
    while True:
        now = replay.now()
        if now > session.end_s:
            break
        frame = assembler.assemble(now)
        observation = build_dataset_frame(features, observation_of(frame, args.fps), "observation")
        action = build_dataset_frame(features, action_of(frame), "action")
        dataset.add_frame({**observation, **action, "task": "benchmark"})
        frame_times.append(frame.time_s)
        blocks.append(frame.wrench_block)
        next_tick += period_wall_s
        sleep_s = next_tick - time.perf_counter()
        if sleep_s > 0:
            time.sleep(sleep_s)
        else:
            late += 1
    loop_wall_s = time.perf_counter() - wall_start
    replay.stop()
    dataset.save_episode()
    dataset.finalize()
    total_wall_s = time.perf_counter() - wall_start

    times, _ = unblock(np.stack(blocks), np.asarray(frame_times))
    first_block_start = frame_times[0] - 1.0 / args.fps
    # Samples still in flight when the last frame was assembled belong to the next frame, not to this
    # recording: the span ends at the newest sample recorded (a loss inside it shows up as a gap).
    last_recorded_s = float(times.max()) + 1e-5
    in_span = np.count_nonzero((session.wrench_times_s > first_block_start) & (session.wrench_times_s <= last_recorded_s))
    recorded = len(times)
    dropped = in_span - recorded + assembler.block_overflow
    gaps = int(np.count_nonzero(np.diff(np.sort(times)) > 1.5 / 360.0))
    recorded_s = frame_times[-1] - frame_times[0] + 1.0 / args.fps
    reloaded = LeRobotDataset("local/bench_recorder", root=workdir / "dataset")
    print(f"session: {args.duration_s:g} s of 2 x 360 Hz force, 60 Hz RGB 320x240, 30 Hz depth; replayed at {args.speed:g}x, {args.fps} fps")
    print(f"frames recorded: {len(frame_times)} (reloaded: {reloaded.num_frames}); ticks late: {late}")
    print(f"force samples recorded: {recorded} per finger ({2 * recorded} wrenches), dropped: {dropped} (gaps in the sample stream: {gaps})")
    print(f"rgb samples pushed: {replay.pushed['rgb']}, depth samples pushed: {replay.pushed['depth']}")
    print(f"achieved speed: {recorded_s / loop_wall_s:.2f}x real time while recording (target {args.speed:g}x); "
          f"{recorded_s / total_wall_s:.2f}x including the episode's video encoding ({total_wall_s - loop_wall_s:.1f} s)")


if __name__ == "__main__":
    main()
