#!/usr/bin/env bash
# Reproduce the paper's policy comparison (SPEC 7) in simulation: for each task, record expert
# demonstrations, label them, train ACP, DP w/ F and DP with fixed seeds, evaluate every scenario;
# then the in-the-wild study (ACP trained on lab vs diverse-scene skewering data, evaluated in the
# held-out cluttered scene); and write docs/results.md with `umift report`. Every stage is skipped
# when its output exists, so rerunning resumes. Uses a GPU when one is present.
#
#   bash examples/reproduce_sim.sh                                    # paper scale (GPU: days on a CPU)
#   EPISODES=30 STEPS=1000 bash examples/reproduce_sim.sh             # the CPU scale of docs/results.md run A
#
# Scale knobs (environment variables): TASKS, EPISODES (demos per task; default the paper's counts),
# WILD_EPISODES (diverse-scene skewering demos; default EPISODES, else the paper's 630), STEPS (training steps per policy),
# BATCH, EVAL_EPISODES (per scenario, >= 5), JOBS (evaluations run side by side), SEED, WORK, WILD (0 skips
# the in-the-wild study), RESULTS (the markdown written, default docs/results.md), EXECUTION_NOISE_MM
# (DART-style noise on the experts' commanded positions, `umift sim-record --execution-noise-mm`; default 0),
# EXECUTION_NOISE_DEG (the same on their yaw, `--execution-noise-deg`; default 0; docs/results.md run S: 5).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin
WORK=${WORK:-outputs/reproduce}
TASKS=${TASKS:-"WhiteboardWipe-v0 SkewerZucchini-v0 BulbInsertion-v0"}
EVAL_EPISODES=${EVAL_EPISODES:-5}
JOBS=${JOBS:-2}
SEED=${SEED:-0}
WILD=${WILD:-1}
RESULTS=${RESULTS:-docs/results.md}
EXECUTION_NOISE_MM=${EXECUTION_NOISE_MM:-0}
EXECUTION_NOISE_DEG=${EXECUTION_NOISE_DEG:-0}
if $BIN/python -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)'; then
  DEVICE=cuda; STEPS=${STEPS:-60000}; BATCH=${BATCH:-128}; WORKERS=8; POLICY_SIZE=()
else
  # On a CPU: the demo's small network (`umift demo --print-policy-flags`; lerobot_umift/demo.py says
  # why each flag), one BLAS thread per process and two loader workers (measured 2x faster on 2 cores
  # than two BLAS threads fighting one worker).
  DEVICE=cpu; STEPS=${STEPS:-3000}; BATCH=${BATCH:-16}; WORKERS=2; export OMP_NUM_THREADS=1
  mapfile -t POLICY_SIZE < <($BIN/umift demo --print-policy-flags)
  [ ${#POLICY_SIZE[@]} -gt 0 ] || { echo "umift demo --print-policy-flags printed nothing: is the venv installed (make venv)?" >&2; exit 1; }
fi
WARMUP=$(( STEPS / 10 > 2000 ? 2000 : (STEPS / 10 > 0 ? STEPS / 10 : 1) ))
declare -A PAPER_DEMOS=([WhiteboardWipe-v0]=275 [SkewerZucchini-v0]=200 [BulbInsertion-v0]=200)
declare -A SCENARIOS=([WhiteboardWipe-v0]="normal board_height table_height new_color narrow_eraser"
                      [SkewerZucchini-v0]="normal yellow thicker fork"
                      [BulbInsertion-v0]="normal table_height stiffer_socket")
WILD_TASK=SkewerZucchini-v0
export WANDB_MODE=disabled
# Offline by default only where nothing is downloaded: the CPU configuration's backbones start from random
# weights; the paper size's pretrained CLIP comes from the Hub at its first run.
if [[ " ${POLICY_SIZE[*]} " == *" --policy.pretrained_backbone=false "* ]]; then export HF_HUB_OFFLINE=${HF_HUB_OFFLINE:-1}; fi
mkdir -p "$WORK"
TIMINGS=$WORK/timings.tsv
start=$(date +%s)

timed() {  # timed NAME COMMAND...: run, append "name seconds" to the timings file
  local name=$1; shift
  local t0; t0=$(date +%s)
  "$@"
  echo -e "$name\t$(( $(date +%s) - t0 ))" >> "$TIMINGS"
}

record_and_label() {  # TASK EPISODES NAME [SCENE]
  local task=$1 episodes=$2 name=$3 scene=${4:-}
  local raw=$WORK/data/$name/raw labelled=$WORK/data/$name/labelled
  [ -f "$raw/meta/info.json" ] || timed "record $name" $BIN/umift sim-record --task "$task" --episodes "$episodes" \
      --seed "$SEED" --repo-id "local/${name}_raw" --root "$raw" ${scene:+--scene "$scene"} \
      --execution-noise-mm "$EXECUTION_NOISE_MM" --execution-noise-deg "$EXECUTION_NOISE_DEG"
  [ -f "$labelled/meta/info.json" ] || timed "label $name" $BIN/umift label "local/${name}_raw" --root "$raw" \
      --output-repo-id "local/${name}" --output-root "$labelled"
}

train() {  # DATA_NAME VARIANT TRAIN_DIR
  local name=$1 variant=$2 dir=$3
  [ -d "$dir/checkpoints/last/pretrained_model" ] && return 0
  rm -rf "$dir"  # an interrupted run restarts (lerobot-train refuses an existing output_dir)
  timed "train $name $variant ($STEPS steps)" $BIN/lerobot-train --policy.type=acp_umift --policy.variant="$variant" \
      --policy.push_to_hub=false --policy.device=$DEVICE --dataset.repo_id="local/${name}" \
      --dataset.root="$WORK/data/$name/labelled" --steps="$STEPS" --batch_size="$BATCH" --num_workers=$WORKERS \
      --save_freq="$STEPS" --log_freq=100 --output_dir="$dir" --seed="$SEED" --wandb.enable=false \
      --policy.scheduler_warmup_steps=$WARMUP "${POLICY_SIZE[@]}"
}

evaluate() {  # CHECKPOINT TASK SCENARIO OUT [SCENE]: one lerobot-eval run, skipped when done
  local checkpoint=$1 task=$2 scenario=$3 out=$4 scene=${5:-lab}
  [ -f "$out/eval_info.json" ] && return 0
  local t0; t0=$(date +%s)
  $BIN/lerobot-eval --policy.path="$checkpoint" --env.type=umift --env.task="$task" --env.scenario="$scenario" \
      --env.scene="$scene" --env.observation_height=96 --env.observation_width=96 --eval.n_episodes="$EVAL_EPISODES" \
      --eval.batch_size=1 --eval.use_async_envs=false --policy.device=$DEVICE --output_dir="$out" --seed=1000 \
      > "$out.log" 2>&1 || { echo "lerobot-eval failed, see $out.log" >&2; return 1; }
  echo -e "eval $out\t$(( $(date +%s) - t0 ))" >> "$TIMINGS"
}
export -f evaluate
export BIN WORK EVAL_EPISODES DEVICE TIMINGS

for task in $TASKS; do
  record_and_label "$task" "${EPISODES:-${PAPER_DEMOS[$task]}}" "$task"
  jobs_file=$WORK/eval_jobs_$task.txt; : > "$jobs_file"
  for variant in acp dp_force dp; do
    train "$task" "$variant" "$WORK/train/$task/$variant"
    for scenario in ${SCENARIOS[$task]}; do
      out=$WORK/eval/$task/$variant/$scenario; mkdir -p "$(dirname "$out")"
      echo "$WORK/train/$task/$variant/checkpoints/last/pretrained_model $task $scenario $out" >> "$jobs_file"
    done
  done
  xargs -P "$JOBS" -L 1 bash -c 'evaluate "$@"' _ < "$jobs_file"
done

if [ "$WILD" = 1 ]; then
  # The lab-data ACP of the main table (recorded and trained here when TASKS left the task out).
  record_and_label "$WILD_TASK" "${EPISODES:-${PAPER_DEMOS[$WILD_TASK]}}" "$WILD_TASK"
  train "$WILD_TASK" acp "$WORK/train/$WILD_TASK/acp"
  # Spread over the 15 training scenes (the held-out scene is never recorded): EPISODES as the lab data, else
  # the paper's 630 against its 200 lab demos.
  record_and_label "$WILD_TASK" "${WILD_EPISODES:-${EPISODES:-630}}" "${WILD_TASK}_wild" wild
  train "${WILD_TASK}_wild" acp "$WORK/train/${WILD_TASK}_wild/acp"
  mkdir -p "$WORK/eval_wild"
  for data in lab in-the-wild; do
    name=$WILD_TASK; [ "$data" = lab ] || name=${WILD_TASK}_wild
    out=$WORK/eval_wild/$data
    echo "$WORK/train/$name/acp/checkpoints/last/pretrained_model $WILD_TASK normal $out wild_test"
  done | xargs -P "$JOBS" -L 1 bash -c 'evaluate "$@"' _
  for data in lab in-the-wild; do
    $BIN/python -c "import sys; from lerobot_umift.evaluation.report import write_run_info as w; w(sys.argv[1], 'acp', '$WILD_TASK', 'normal', 'wild_test', sys.argv[2])" \
        "$WORK/eval_wild/$data" "$data"
  done
fi

reports=("$WORK/eval"); [ "$WILD" = 1 ] && reports+=("$WORK/eval_wild")
$BIN/umift report "${reports[@]}" --output "$WORK/report"
# docs/results.md: the generated part (run header, tables, stage times) is rewritten; the title and summary
# above it and the discussion below it are kept (lerobot_umift/evaluation/results_doc.py).
{
  echo "Produced by \`examples/reproduce_sim.sh\` on device $DEVICE: ${EPISODES:-the paper counts of} demonstrations per task,"
  echo "batch $BATCH, warm-up a tenth of the steps (steps per policy: the train lines of the stage times below), seed $SEED for recording and training,"
  echo "eval seed 1000, $EVAL_EPISODES episodes per scenario; wall time of the run that finished it: $(( ($(date +%s) - start) / 60 )) min."
  echo "Rows: our simulation; 'Paper overall' is the real-robot figure of SPEC 7."
  echo
  cat "$WORK/report/results.md"
  echo
  echo "Stage wall times in seconds (\`$TIMINGS\`):"
  echo
  echo '```'
  cat "$TIMINGS"
  echo '```'
} > "$WORK/report/generated.md"
$BIN/python -m lerobot_umift.evaluation.results_doc "$WORK/report/generated.md" "$RESULTS"
cp "$WORK"/report/*.png "$(dirname "$RESULTS")"/ 2>/dev/null || true
