"""Child of test_selfcheck.py, run inside YADE: prints what the plugin registered and its self-check report.
With an argument, also loads that saved scene and tries to run it."""
import sys

import segforce
import yade.wrapper

print("REGISTERED", ",".join(n for n in segforce.ENGINES if hasattr(yade.wrapper, n)))
print("REPORT", segforce.plugin_report())
if len(sys.argv) > 1:
    O.load(sys.argv[1])
    try:
        O.step()
        print("RAN")
    except Exception as e:
        print("REFUSED", e)
