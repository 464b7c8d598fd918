#!/bin/sh
# call 1: unpack the bundle; the path-move test: a TINY run stopped on the CPU path here resumed with --gpu, and the
# same TINY uninterrupted with --gpu.
T="--size smoke --L 4 --W 3 --H 8 --avg-start 0.01 --avg-end 0.04 --sample 0.005 --progress-every 1 --restart-every 0.005"
rm -rf /tmp/tiny_m /tmp/tiny_g; cp -r .devcarry/tiny_stopped /tmp/tiny_m
THREADS=1 KILL_AFTER=20 sh benchmarks/offload/flow_device.sh .devcarry $OUT/moved 120 /tmp/tiny_m linear-gravity --resume /tmp/tiny_m --gpu
THREADS=1 KILL_AFTER=20 sh benchmarks/offload/flow_device.sh .devcarry $OUT/gpu_full 120 /tmp/tiny_g linear-gravity $T --gpu --out /tmp/tiny_g
df -h /tmp | tail -1; nvidia-smi --query-gpu=name,memory.used --format=csv,noheader
