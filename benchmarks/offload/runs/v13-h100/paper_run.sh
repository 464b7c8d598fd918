#!/bin/sh
# paper_run.sh TAG FLOW LIMIT_S [new]: one flow in the paper's box on the GPU, in /tmp/TAG. new: start it as
# validation/figure.py would (--size paper --seed 1 --offload cuda); otherwise resume it there (the machine keeps /tmp
# while warm). Everything of the run comes back as one tar in 15 MiB parts (a call returns at most 8 files of 16 MiB).
TAG=${1:?usage: paper_run.sh TAG FLOW LIMIT_S [new]}; FLOW=${2:?usage}; LIMIT=${3:?usage}
if [ "${4:-}" = new ]; then rm -rf /tmp/$TAG; set -- --size paper --seed 1 --offload cuda --out /tmp/$TAG
else set -- --resume /tmp/$TAG; fi
rm -rf /tmp/${TAG}_out
KILL_AFTER=40 sh benchmarks/offload/flow_device.sh .devcarry /tmp/${TAG}_out $LIMIT /tmp/$TAG $FLOW "$@"
cp /tmp/${TAG}_out/gpu.txt $OUT/
tar -C /tmp -cf - $TAG ${TAG}_out | split -b 15m - $OUT/$TAG.tar.
df -h /tmp | tail -1; ls -la $OUT
