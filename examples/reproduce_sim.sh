#!/usr/bin/env bash
# Reproduce the paper's policy comparison (SPEC 7) in simulation: for each task, record expert
# demonstrations, label them, train ACP, DP w/ F and DP with fixed seeds, evaluate every scenario;
# then the in-the-wild study (ACP trained on lab vs diverse-scene skewering data, evaluated in the
# held-out cluttered scene); and write docs/results.md with `umift report`. Uses a GPU when one is present.
#
#   bash examples/reproduce_sim.sh                                    # paper scale (GPU: days on a CPU)
#   EPISODES=30 STEPS=1000 bash examples/reproduce_sim.sh             # run A's counts, today's CPU configuration
#
# Resumable: each stage marks its output finished with the settings that made it (`<output>.done`,
# lerobot_umift/stages.py). A rerun skips what is finished, makes again what an interrupted run left
# unfinished, resumes an interrupted training from its last checkpoint, and refuses a work folder made with
# other settings (WORK/settings.txt; use another WORK). Every knob is checked before anything runs.
#
# Knobs (environment variables; defaults in brackets):
#   TASKS      the tasks [all three: WhiteboardWipe-v0 SkewerZucchini-v0 BulbInsertion-v0]
#   EPISODES   demonstrations per task [the paper's: 275 wipe, 200 skewer, 200 bulb]
#   WILD       1 runs the in-the-wild study, 0 skips it [1]
#   WILD_EPISODES  diverse-scene skewering demonstrations [EPISODES, else the paper's 630]
#   STEPS      training steps per policy [GPU 60000, CPU 3000]    BATCH  batch size [GPU 128, CPU 16]
#   SAVE_FREQ  checkpoint every this many steps, what an interrupted training resumes from [a quarter of STEPS]
#   EVAL_EPISODES  episodes per scenario, at least 5 [5]           JOBS   evaluations run side by side [2]
#   SEED       recording and training seed [0] (evaluation seed 1000)
#   EXECUTION_NOISE_MM, EXECUTION_NOISE_DEG  DART-style noise on the experts' commanded positions and yaw
#              (`umift sim-record --execution-noise-mm/-deg`) [0, 0; docs/results.md run S: 3 and 5]
#   WORK       where every output goes [outputs/reproduce]
#   RESULTS    the markdown page written [docs/results.md: its generated part is rewritten, the rest kept]
# WORK and RESULTS are relative to the folder the script is called from; the defaults lie in the repository.
set -euo pipefail
die() { echo "reproduce_sim.sh: $*" >&2; exit 2; }
absolute() { case $1 in /*) echo "$1" ;; *) echo "$CALLER/$1" ;; esac; }
CALLER=$PWD
cd "$(dirname "$0")/.."
BIN=.venv/bin
[ -x $BIN/python ] || die "no $BIN/python: install the project first (make venv)"
declare -A PAPER_DEMOS=([WhiteboardWipe-v0]=275 [SkewerZucchini-v0]=200 [BulbInsertion-v0]=200)
declare -A SCENARIOS=([WhiteboardWipe-v0]="normal board_height table_height new_color narrow_eraser"
                      [SkewerZucchini-v0]="normal yellow thicker fork"
                      [BulbInsertion-v0]="normal table_height stiffer_socket")
WILD_TASK=SkewerZucchini-v0

# Every knob is checked here, before anything is recorded or trained.
whole() {  # NAME VALUE MIN: VALUE must be a whole number >= MIN
  [[ $2 =~ ^[0-9]+$ ]] && (( 10#$2 >= $3 )) || die "$1 must be a whole number of at least $3, got '$2'"
}
TASKS=${TASKS-"WhiteboardWipe-v0 SkewerZucchini-v0 BulbInsertion-v0"}
[ -n "${TASKS// /}" ] || die "TASKS is empty: name one or more of ${!SCENARIOS[*]}, or unset it for all three"
for task in $TASKS; do
  [ -n "${SCENARIOS[$task]:-}" ] || die "unknown task '$task' in TASKS: the tasks are ${!SCENARIOS[*]}"
done
[ -z "${EPISODES:-}" ] || whole EPISODES "$EPISODES" 1
[ -z "${WILD_EPISODES:-}" ] || whole WILD_EPISODES "$WILD_EPISODES" 1
[ -z "${STEPS:-}" ] || whole STEPS "$STEPS" 1
[ -z "${BATCH:-}" ] || whole BATCH "$BATCH" 1
[ -z "${SAVE_FREQ:-}" ] || whole SAVE_FREQ "$SAVE_FREQ" 1
EVAL_EPISODES=${EVAL_EPISODES:-5}; whole EVAL_EPISODES "$EVAL_EPISODES" 5
JOBS=${JOBS:-2}; whole JOBS "$JOBS" 1
SEED=${SEED:-0}; whole SEED "$SEED" 0
WILD=${WILD:-1}; [[ $WILD == 0 || $WILD == 1 ]] || die "WILD must be 1 (run the in-the-wild study) or 0 (skip it), got '$WILD'"
EXECUTION_NOISE_MM=${EXECUTION_NOISE_MM:-0}
EXECUTION_NOISE_DEG=${EXECUTION_NOISE_DEG:-0}
for knob in EXECUTION_NOISE_MM EXECUTION_NOISE_DEG; do
  [[ ${!knob} =~ ^[0-9]+([.][0-9]+)?$ ]] || die "$knob must be a number of at least 0, got '${!knob}'"
done
WORK=$( [ -n "${WORK:-}" ] && absolute "$WORK" || echo "$PWD/outputs/reproduce" )
RESULTS=$( [ -n "${RESULTS:-}" ] && absolute "$RESULTS" || echo "$PWD/docs/results.md" )

if $BIN/python -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)'; then
  DEVICE=cuda; STEPS=${STEPS:-60000}; BATCH=${BATCH:-128}; WORKERS=8; POLICY_SIZE=()
else
  # On a CPU: the demo's small network (`umift demo --print-policy-flags`; lerobot_umift/demo.py says
  # why each flag), one BLAS thread per process and two loader workers (measured 2x faster on 2 cores
  # than two BLAS threads fighting one worker).
  DEVICE=cpu; STEPS=${STEPS:-3000}; BATCH=${BATCH:-16}; WORKERS=2; export OMP_NUM_THREADS=1
  mapfile -t POLICY_SIZE < <($BIN/umift demo --print-policy-flags)
  [ ${#POLICY_SIZE[@]} -gt 0 ] || die "umift demo --print-policy-flags printed nothing: is the venv installed (make venv)?"
fi
SAVE_FREQ=${SAVE_FREQ:-$(( (STEPS + 3) / 4 ))}
WARMUP=$(( STEPS / 10 > 2000 ? 2000 : (STEPS / 10 > 0 ? STEPS / 10 : 1) ))
export WANDB_MODE=disabled
# Offline by default only where nothing is downloaded: the CPU configuration's backbones start from random
# weights; the paper size's pretrained CLIP comes from the Hub at its first run.
if [[ " ${POLICY_SIZE[*]} " == *" --policy.pretrained_backbone=false "* ]]; then export HF_HUB_OFFLINE=${HF_HUB_OFFLINE:-1}; fi
echo "reproduce_sim.sh on $DEVICE: tasks $TASKS; ${EPISODES:-the paper counts of} demonstrations; $STEPS steps at batch $BATCH;" \
     "$EVAL_EPISODES episodes per scenario; in the wild: $WILD; outputs in $WORK; page $RESULTS"
# One work folder, one set of settings: the page's header states them for every table in it.
RUN_SETTINGS="EPISODES=${EPISODES:-} STEPS=$STEPS BATCH=$BATCH SEED=$SEED EVAL_EPISODES=$EVAL_EPISODES"
RUN_SETTINGS+=" EXECUTION_NOISE_MM=$EXECUTION_NOISE_MM EXECUTION_NOISE_DEG=$EXECUTION_NOISE_DEG DEVICE=$DEVICE"
if [ -f "$WORK/settings.txt" ]; then
  [ "$(cat "$WORK/settings.txt")" = "$RUN_SETTINGS" ] || die "WORK=$WORK was made with other settings:
  made with: $(cat "$WORK/settings.txt")
  this run:  $RUN_SETTINGS
rerun with the settings it was made with to go on with it, or point WORK at a new folder"
elif [ -n "$(ls -A "$WORK" 2>/dev/null)" ]; then
  die "WORK=$WORK holds files but no settings.txt (another folder, or a run from before reproduce_sim.sh kept its settings): point WORK at a new folder"
fi
mkdir -p "$WORK"
echo "$RUN_SETTINGS" > "$WORK/settings.txt"
TIMINGS=$WORK/timings.tsv
COMMANDS=$WORK/commands.txt
INVOCATION="TASKS=\"$TASKS\" EPISODES=${EPISODES:-} WILD=$WILD WILD_EPISODES=${WILD_EPISODES:-} STEPS=$STEPS BATCH=$BATCH SAVE_FREQ=$SAVE_FREQ"
INVOCATION+=" EVAL_EPISODES=$EVAL_EPISODES SEED=$SEED EXECUTION_NOISE_MM=$EXECUTION_NOISE_MM EXECUTION_NOISE_DEG=$EXECUTION_NOISE_DEG"
INVOCATION+=" bash examples/reproduce_sim.sh"

stage() {  # check|start|done OUTPUT SETTINGS [--resumable]: lerobot_umift/stages.py
  $BIN/python -m lerobot_umift.stages "$@"
}
log_command() {  # COMMAND...: append it, quoted and with the repository's paths relative, to the commands file
  printf '%q ' "$@" | sed "s|$PWD/||g" >> "$COMMANDS"; echo >> "$COMMANDS"
}
timed() {  # timed NAME COMMAND...: run, append "name seconds" to the timings file and the command to the commands file
  local name=$1; shift
  local t0; t0=$(date +%s)
  log_command "$@"
  "$@"
  echo -e "$name\t$(( $(date +%s) - t0 ))" >> "$TIMINGS"
}

ensure() {  # OUTPUT SETTINGS: 0 when OUTPUT is finished with SETTINGS, 1 when it must be made (cleared); refuses other settings
  local rc=0; stage check "$1" "$2" || rc=$?
  case $rc in 0) return 0 ;; 1) return 1 ;; *) exit 2 ;; esac
}

record_and_label() {  # TASK EPISODES NAME [SCENE]
  local task=$1 episodes=$2 name=$3 scene=${4:-}
  local raw=$WORK/data/$name/raw labelled=$WORK/data/$name/labelled
  # What the recording is made with (the labelling adds nothing; the training reads it from the labelled marker).
  local settings="task=$task episodes=$episodes scene=${scene:-lab} seed=$SEED"
  settings+=" execution_noise_mm=$EXECUTION_NOISE_MM execution_noise_deg=$EXECUTION_NOISE_DEG"
  if ! ensure "$raw" "$settings"; then
    timed "record $name" $BIN/umift sim-record --task "$task" --episodes "$episodes" \
      --seed "$SEED" --repo-id "local/${name}_raw" --root "$raw" ${scene:+--scene "$scene"} \
      --execution-noise-mm "$EXECUTION_NOISE_MM" --execution-noise-deg "$EXECUTION_NOISE_DEG"
    stage done "$raw" "$settings"
  fi
  if ! ensure "$labelled" "$settings | labelled"; then
    timed "label $name" $BIN/umift label "local/${name}_raw" --root "$raw" \
      --output-repo-id "local/${name}" --output-root "$labelled"
    stage done "$labelled" "$settings | labelled"
  fi
}

train() {  # DATA_NAME VARIANT TRAIN_DIR: train, resume an interrupted training, or skip a finished one
  local name=$1 variant=$2 dir=$3
  # What the training is made with: its labelled data's settings (that stage's marker), then its own.
  local settings
  settings="$(cat "$WORK/data/$name/labelled.done") | variant=$variant steps=$STEPS batch=$BATCH seed=$SEED"
  settings+=" device=$DEVICE warmup=$WARMUP ${POLICY_SIZE[*]}"
  local rc=0; stage check "$dir" "$settings" --resumable || rc=$?
  case $rc in
    0) return 0 ;;
    3) if [ -f "$dir/checkpoints/last/pretrained_model/train_config.json" ]; then
         echo "resuming the training in $dir from its last checkpoint" >&2
         timed "train $name $variant (resumed)" $BIN/lerobot-train \
           --config_path="$dir/checkpoints/last/pretrained_model/train_config.json" --resume=true
         stage done "$dir" "$settings"; return 0
       fi
       rm -rf "$dir" ;;  # started, but no checkpoint yet: start again
    1) ;;
    *) exit 2 ;;
  esac
  stage start "$dir" "$settings"
  timed "train $name $variant ($STEPS steps)" $BIN/lerobot-train --policy.type=acp_umift --policy.variant="$variant" \
      --policy.push_to_hub=false --policy.device=$DEVICE --dataset.repo_id="local/${name}" \
      --dataset.root="$WORK/data/$name/labelled" --steps="$STEPS" --batch_size="$BATCH" --num_workers=$WORKERS \
      --save_freq="$SAVE_FREQ" --log_freq=100 --output_dir="$dir" --seed="$SEED" --wandb.enable=false \
      --policy.scheduler_warmup_steps=$WARMUP "${POLICY_SIZE[@]}"
  stage done "$dir" "$settings"
}

evaluate() {  # CHECKPOINT TASK SCENARIO OUT [SCENE]: one lerobot-eval run, skipped when finished
  local checkpoint=$1 task=$2 scenario=$3 out=$4 scene=${5:-lab}
  local trained=${checkpoint%/checkpoints/last/pretrained_model}.done  # the training's settings
  local settings; settings="$(cat "$trained") | eval scenario=$scenario scene=$scene episodes=$EVAL_EPISODES seed=1000"
  local rc=0; stage check "$out" "$settings" || rc=$?
  case $rc in 0) return 0 ;; 1) ;; *) return 255 ;; esac  # 255 stops xargs at once
  local t0; t0=$(date +%s)
  local command=($BIN/lerobot-eval --policy.path="$checkpoint" --env.type=umift --env.task="$task" --env.scenario="$scenario"
      --env.scene="$scene" --env.observation_height=96 --env.observation_width=96 --eval.n_episodes="$EVAL_EPISODES"
      --eval.batch_size=1 --eval.use_async_envs=false --policy.device=$DEVICE --output_dir="$out" --seed=1000)
  log_command "${command[@]}"
  "${command[@]}" > "$out.log" 2>&1 || { echo "lerobot-eval failed, see $out.log" >&2; return 1; }
  stage done "$out" "$settings"
  echo -e "eval $out\t$(( $(date +%s) - t0 ))" >> "$TIMINGS"
}
export -f evaluate stage log_command
export BIN WORK EVAL_EPISODES DEVICE TIMINGS COMMANDS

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
STAGE_MINUTES=$(awk -F'\t' '{ s += $2 } END { printf "%d", s / 60 }' "$TIMINGS")
# docs/results.md: the generated part (run header, tables, stage times) is rewritten; the title and summary
# above it and the discussion below it are kept (lerobot_umift/evaluation/results_doc.py).
{
  echo "Produced by \`examples/reproduce_sim.sh\` on device $DEVICE: ${EPISODES:-the paper counts of} demonstrations per task,"
  echo "batch $BATCH, warm-up a tenth of the steps (steps per policy: the train lines of the stage times below), seed $SEED for recording and training,"
  echo "eval seed 1000, $EVAL_EPISODES episodes per scenario; the stages took $STAGE_MINUTES min in all"
  echo "(the sum of the stage times below, over every invocation that made them)."
  echo "Rows: our simulation; 'Paper overall' is the real-robot figure of SPEC 7."
  echo
  cat "$WORK/report/results.md"
  echo
  echo "Made (or resumed) with:"
  echo
  echo '```'
  echo "$INVOCATION"
  echo '```'
  echo
  echo "Each stage's command, as it ran (\`$COMMANDS\`; \`\$WORK\` was $WORK):"
  echo
  echo '```'
  sed "s|$WORK|\$WORK|g" "$COMMANDS"
  echo '```'
  echo
  echo "Stage wall times in seconds (\`$TIMINGS\`):"
  echo
  echo '```'
  cat "$TIMINGS"
  echo '```'
} > "$WORK/report/generated.md"
$BIN/python -m lerobot_umift.evaluation.results_doc "$WORK/report/generated.md" "$RESULTS"
cp "$WORK"/report/*.png "$(dirname "$RESULTS")"/ 2>/dev/null || true
