# The 50-trial evaluation of the shipped policies (seed 0), JSON + level-1 plots into docs/results/.
set -o pipefail
#   bash scripts/evaluate.sh TASK [CONTROLLER_DIR|lqr|lqr-teacher] [PREFIX] [VELOCITY_RESET]
# VELOCITY_RESET: rolling (default), torso or rest (ballbot eval --velocity-reset, docs/protocol.md)
T=$1; C=${2:-data/policies/$T}; P=${3:-rl}; R=${4:-rolling}
for level in 1 2 3 4; do
  ballbot eval --controller $C --task $T --level $level --trials 50 --seed 0 --model data/policies/$T/eval_model.xml \
      --velocity-reset $R --json docs/results/${P}_${T}_L${level}.json --no-progress \
      $( [ $level = 1 ] && echo --plot docs/results/${P}_${T}_L1.png ) 2>&1 | grep -E "this model|trials,"
done
