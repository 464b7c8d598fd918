"""Flow (f - wall-driven shear with gravity) of the paper. Run: build/yade-segforce -n -x scripts/wall-driven-gravity.py [--size smoke|reduced|paper] [options];
--help lists the options (all SI; box sizes in large diameters)."""
from segforce.run import main

main("wall-driven-gravity")
