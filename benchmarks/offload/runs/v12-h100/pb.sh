#!/bin/sh
# pb.sh LIMIT_S: flow (b) in the paper's box on the GPU, started in /tmp/pb as validation/figure.py starts it
rm -rf /tmp/pb /tmp/pb_out
KILL_AFTER=40 sh benchmarks/offload/flow_device.sh .devcarry /tmp/pb_out $1 /tmp/pb exponential --size paper --seed 1 --offload cuda --out /tmp/pb
cp /tmp/pb_out/gpu.txt $OUT/
tar -C /tmp -cf - pb pb_out | split -b 15m - $OUT/pb.tar.
ls -la $OUT
