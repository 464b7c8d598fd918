"""Flow (g - vertical chute (gravity along the walls)) of the paper. Run: build/yade-segforce -n -x scripts/vertical-chute.py [--size smoke|reduced|paper] [options];
--help lists the options (all SI; box sizes in large diameters)."""
from segforce.run import main

main("vertical-chute")
