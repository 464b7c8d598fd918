#!/bin/sh
# pa.sh LIMIT_S [move]: flow (a) in the paper's box on the GPU, continued in /tmp/pa (move: copy the carried CPU run
# there first and resume it with --gpu). Everything of the run comes back as one tar split into 15 MiB parts.
LIMIT=${1:-540}
MOVE=
if [ "${2:-}" = move ]; then rm -rf /tmp/pa; cp -r results/figures/runs/linear-gravity-paper /tmp/pa; rm -f /tmp/pa/.lock; MOVE=--gpu; fi
rm -rf /tmp/pa_out
KILL_AFTER=40 sh benchmarks/offload/flow_device.sh .devcarry /tmp/pa_out $LIMIT /tmp/pa linear-gravity --resume /tmp/pa $MOVE
cp /tmp/pa_out/gpu.txt $OUT/
tar -C /tmp -cf - pa pa_out | split -b 15m - $OUT/pa.tar.
ls -la $OUT
