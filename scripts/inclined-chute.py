"""Flow (h - inclined chute with a free surface) of the paper. Run: build/yade-segforce -n -x scripts/inclined-chute.py [--size smoke|reduced|paper] [options];
--help lists the options (all SI; box sizes in large diameters)."""
from segforce.run import main

main("inclined-chute")
