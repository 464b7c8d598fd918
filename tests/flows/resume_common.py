"""What the resume and fault-injection tests share: a tiny flow (a) run, and how to launch and compare runs."""
import json
import os
import subprocess

BUILD = os.environ["SEGFORCE_BUILD_DIR"]
SCRIPT = os.path.join(os.environ["SEGFORCE_SOURCE_DIR"], "scripts", "linear-gravity.py")
TINY = ["--size", "smoke", "--L", "4", "--W", "3", "--H", "8", "--avg-start", "0.01", "--avg-end", "0.04", "--sample", "0.005",
        "--progress-every", "1", "--restart-every", "0.005"]
COMPARED = ("F_l", "F_s", "F_l_std", "F_s_std", "u", "p", "c_l", "phi", "model_F_l")


def launch(*args, flow="linear-gravity"):
    return [os.path.join(BUILD, "yade-segforce"), "-n", "-x", os.path.join(os.path.dirname(SCRIPT), flow + ".py")] + list(args)


def run(*args, env=None, preexec_fn=None, timeout=900, flow="linear-gravity"):
    r = subprocess.run(launch(*args, flow=flow), capture_output=True, text=True, timeout=timeout, env=dict(os.environ, **(env or {})),
                       preexec_fn=preexec_fn)
    return r.returncode, r.stdout + r.stderr


def summary(d):
    with open(os.path.join(d, "summary.json")) as f:
        return json.load(f)


def same_numbers(test, a, b):
    """The summaries of two runs agree to the last bit: steps, samples, every layer's forces and fields, the lid, and
    the steady-state record (segforce.steady: every value of its series and the verdict)."""
    test.assertEqual((a["steps"], a["samples"]), (b["steps"], b["samples"]))
    for la, lb in zip(a["layers"], b["layers"]):
        for key in COMPARED:
            test.assertEqual(la[key], lb[key], key)
    test.assertEqual(a["lid"], b["lid"])
    test.assertEqual(a["steady"], b["steady"])
