#!/bin/bash
set -eo pipefail
# Checkpoint selection on validation seed 1 (the reported evaluation uses seed 0):
#   bash scripts/validate.sh RUN_DIR TASK TRIALS STEP...   (STEP = ws for the imitation-only policy)
#   LEVELS='1 3' bash scripts/validate.sh ...   validates other levels than the default 1 3 4
#   MODEL=M.xml bash scripts/validate.sh ...    on another model than the run's models/eval.xml (a --model run)
RUN=$1; T=$2; N=$3; shift 3
for S in "$@"; do
  D=$RUN/val/$S; mkdir -p $D
  if [ "$S" = ws ]; then cp $RUN/warm_start/* $D/
  elif [ "$S" = final ]; then cp $RUN/policy.zip $RUN/vecnormalize.pkl $RUN/config.json $D/
  else cp $RUN/checkpoints/ppo_${S}_steps.zip $D/policy.zip; cp $RUN/checkpoints/ppo_vecnormalize_${S}_steps.pkl $D/vecnormalize.pkl; cp $RUN/config.json $D/; fi
  for L in ${LEVELS:-1 3 4}; do
    ballbot eval --controller $D --task $T --level $L --trials $N --seed 1 --model ${MODEL:-$RUN/models/eval.xml} \
      --json $D/val_L$L.json --no-progress --workers 2 2>&1 | grep "this model" | sed "s/^/$S L$L /"
  done
done
