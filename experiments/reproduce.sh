#!/usr/bin/env bash
# The paper's study in resumable chunks: one results directory per preset, repetition
# count and group of robots, docs/reproduction/PRESET/rREPS-ROBOTS/, each small enough to carry
# to a GPU machine and back. Every call walks the chunks in order and runs (or resumes) the first
# ones that are not finished, for at most MINUTES minutes in all (then SIGINT: the run stops after
# its tick and resumes next call), so one command advances the study whenever a machine is at hand.
# A finished chunk is sealed and archived (`lsevo seal --archive`): one evaluations part with
# every trial's fitness and each run's best parameters, no learner state; an archived chunk is
# done and skipped (rerunning its command into another directory gives back every row).
#
#   experiments/reproduce.sh [PRESET ...]        presets: paper (default), paper-code
#   REPS=30 MINUTES=9 CHUNKS="snake spider ..." experiments/reproduce.sh paper paper-code
#
# REPS (default 30) is the repetitions of every chunk; fewer make a reduced slice, named so in
# its directory. CHUNKS (default: the paper's three named robots alone, then the other 17 suite
# robots in groups) are comma-joined robot groups. Then `lsevo report` over a preset's chunk
# directories of one REPS is the experiment's report:
#   lsevo report docs/reproduction/paper/r30-* --out docs/reproduction/paper/report-r30
# A run that stalls (a tick that never ends: exit status 75, `lsevo run --stall-timeout`) is
# resumed at once, up to RETRIES (default 5) times a chunk.
# Exit status: 0 when every chunk is finished, 130 when time ran out first, else lsevo's.
set -uo pipefail
cd "$(dirname "$0")/.."
reps=${REPS:-30}
minutes=${MINUTES:-0}  # 0: no limit
retries=${RETRIES:-5}  # resumes of a chunk whose run stalled (exit 75, lsevo run --stall-timeout)
chunks=${CHUNKS:-"snake spider pentapod insect,gecko,penguin babya,babyb,blokky,garrix \
linkin,longleg,queen,salamander squarish,stingray,tinlicker,turtle ww,zappa"}
presets=("${@:-paper}")
start=$(date +%s)
run_chunk() {  # lsevo run of chunk $out ($robots of $preset) in the time left
  local limit=()
  if [ "$minutes" -gt 0 ]; then
    local left=$((minutes * 60 - ($(date +%s) - start)))
    [ "$left" -gt 10 ] || { echo "reproduce: time is up before $out" >&2; return 130; }
    limit=(timeout --signal=INT --kill-after=120 "$left")
  fi
  "${limit[@]}" lsevo run "experiments/$preset.toml" --out "$out" --robots "$robots" \
    --repetitions "$reps"
}
for preset in "${presets[@]}"; do
  for robots in $chunks; do
    out="docs/reproduction/$preset/r$reps-${robots//,/-}"
    if grep -qs '"archived": true' "$out/checkpoint.json"; then continue; fi
    echo "reproduce: $out" >&2
    run_chunk
    status=$? tries=0
    while [ "$status" -eq 75 ] && [ "$tries" -lt "$retries" ]; do  # stalled: resume it
      tries=$((tries + 1))
      echo "reproduce: $out stalled; resuming it (retry $tries of $retries)" >&2
      run_chunk
      status=$?
    done
    [ "$status" -eq 0 ] || exit "$status"
    lsevo seal --archive "$out" || exit  # small to commit and to carry
  done
done
