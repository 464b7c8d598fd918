"""Flow (c - controlled parabolic profile, g = 0) of the paper. Run: build/yade-segforce -n -x scripts/parabolic.py [--size smoke|reduced|paper] [options];
--help lists the options (all SI; box sizes in large diameters)."""
from segforce.run import main

main("parabolic")
