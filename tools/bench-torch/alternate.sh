#!/bin/bash
# Alternate kata's training epoch and PyTorch's, round by round, on the same
# machine, with the hypervisor's steal over each measurement (from
# /proc/stat): the side-by-side table of README's "The training epoch beside
# PyTorch".
#
#   tools/bench-torch/alternate.sh [ROUNDS] [KATA] [PYTHON]
#
# ROUNDS defaults to 5, KATA to target/release/kata, PYTHON to
# /tmp/torchvenv/bin/python (a venv with `pip install torch numpy`).
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-5}
kata=${2:-target/release/kata}
python=${3:-/tmp/torchvenv/bin/python}
# steal and total jiffies of all CPUs
jiffies() { awk '/^cpu /{print $9, $2+$3+$4+$5+$6+$7+$8+$9}' /proc/stat; }
pct() { echo $(( 100 * ($3 - $1) / ($4 - $2 + 1) )); }
for r in $(seq 1 "$rounds"); do
  read -r s0 t0 < <(jiffies)
  k=$("$kata" bench model --reps 50 | python3 -c \
    'import json,sys; m=json.load(sys.stdin); print(json.dumps({k: v for k, v in m.items() if k.startswith("train_epoch")}))')
  read -r s1 t1 < <(jiffies)
  p=$("$python" tools/bench-torch/epoch.py --threads 2 --reps 50 | python3 -c \
    'import json,sys; print(json.dumps(json.load(sys.stdin)["train_epoch_ms"]))')
  read -r s2 t2 < <(jiffies)
  echo "$(date +%H:%M) round $r: kata $k (steal $(pct "$s0" "$t0" "$s1" "$t1")%) | torch $p (steal $(pct "$s1" "$t1" "$s2" "$t2")%)"
done
