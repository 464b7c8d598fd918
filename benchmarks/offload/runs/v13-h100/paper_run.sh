#!/bin/sh
# paper_run.sh TAG FLOW LIMIT_S [new | from=DIR]: one flow in the paper's box on the GPU, in /tmp/TAG.
#   new       start it as validation/figure.py would (--size paper --seed 1 --offload cuda)
#   from=DIR  a run carried in DIR (made on the CPU path here, or an earlier machine's): copied to /tmp/TAG, resumed
#             with --gpu (a move from the CPU path, or a resume naming its own path)
#   (none)    resume /tmp/TAG (the machine keeps /tmp while warm)
# Everything of the run comes back as one tar in 15 MiB parts (a call returns at most 8 files of 16 MiB).
TAG=${1:?usage: paper_run.sh TAG FLOW LIMIT_S [new | from=DIR]}; FLOW=${2:?usage}; LIMIT=${3:?usage}
case "${4:-}" in
  new) rm -rf /tmp/$TAG; set -- --size paper --seed 1 --offload cuda --out /tmp/$TAG ;;
  from=*) rm -rf /tmp/$TAG; cp -r "${4#from=}" /tmp/$TAG && rm -f /tmp/$TAG/.lock || exit 1; set -- --resume /tmp/$TAG --gpu ;;
  "") set -- --resume /tmp/$TAG ;;
  *) echo "paper_run.sh: unknown mode ${4} (new, from=DIR or none)" >&2; exit 2 ;;
esac
rm -rf /tmp/${TAG}_out
KILL_AFTER=40 sh benchmarks/offload/flow_device.sh .devcarry /tmp/${TAG}_out $LIMIT /tmp/$TAG $FLOW "$@"
cp /tmp/${TAG}_out/gpu.txt $OUT/
tar -C /tmp -cf - $TAG ${TAG}_out | split -b 15m - $OUT/$TAG.tar.
df -h /tmp | tail -1; ls -la $OUT
