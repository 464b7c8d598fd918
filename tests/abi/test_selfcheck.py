"""The load-time ABI self-check accepts the real build and rejects deliberately wrong ones, saying why.

Runs YADE (through build/yade-segforce) on plugin builds kept in their own shadow prefixes:
build/yade-prefix (the real one) and build/abi-faults/{shift-field,swap-virtual} (one fault each)."""
import os
import re
import subprocess
import sys
import tempfile
import unittest

BUILD = os.environ["SEGFORCE_BUILD_DIR"]
HERE = os.path.dirname(os.path.abspath(__file__))
LAUNCHER = os.path.join(BUILD, "yade-segforce")


def yade(prefix, script, *args, pythonpath=None):
    env = dict(os.environ, SEGFORCE_YADE_PREFIX=prefix)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run([LAUNCHER, "-n", "-x", os.path.join(HERE, script)] + list(args), env=env,
                       capture_output=True, text=True, timeout=300)
    return r.returncode, r.stdout + r.stderr


def line(out, key):
    m = re.search("^%s ?(.*)$" % key, out, re.M)
    return m.group(1) if m else None


class SelfCheck(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.saved = os.path.join(cls.tmp.name, "scene.xml")
        rc, out = yade(os.path.join(BUILD, "yade-prefix"), "save_scene.py", cls.saved)
        assert rc == 0, out

    def test_real_build_passes(self):
        rc, out = yade(os.path.join(BUILD, "yade-prefix"), "probe.py", self.saved)
        self.assertEqual(rc, 0, out)
        self.assertEqual(line(out, "REGISTERED"), "LayerRestoringForce,VelocityProfileStabilizer,SmoothWall")
        self.assertEqual(line(out, "REPORT"), "")
        self.assertEqual(line(out, "RAN"), "", out)
        self.assertNotIn("self-check failed", out)

    def test_shifted_field_is_caught_by_the_round_trip(self):
        rc, out = yade(os.path.join(BUILD, "abi-faults", "shift-field"), "probe.py", self.saved)
        self.assertEqual(line(out, "REGISTERED"), "", out)
        self.assertRegex(out, r"segforce ABI self-check failed \[field round trip\]: Sphere::radius: YADE's Python API has 0\.00125, "
                              r"the segforce view reads ")
        self.assertRegex(line(out, "REPORT"), r"^segforce ABI self-check failed \[field round trip\]: Sphere::radius")
        # classes known to YADE's factory (they came with the saved scene) still refuse to run
        self.assertRegex(line(out, "REFUSED") or "", r"refuses to run: segforce ABI self-check failed")

    def test_swapped_virtual_is_caught_by_the_vtable_check(self):
        rc, out = yade(os.path.join(BUILD, "abi-faults", "swap-virtual"), "probe.py")
        self.assertEqual(line(out, "REGISTERED"), "", out)
        self.assertRegex(out, r"self-check failed \[vtable LayerRestoringForce\]: slot 12 of LayerRestoringForce is "
                              r"segforce::LayerRestoringForce::action\(\), YADE's GlobalEngine has yade::Engine::isActivated\(\) there")

    def test_a_yade_with_another_real_type_is_refused(self):
        # fake-real/sitecustomize.py makes yade.config report a 128-bit Real (Debian ships only yade-double)
        rc, out = yade(os.path.join(BUILD, "yade-prefix"), "probe.py", self.saved, pythonpath=os.path.join(HERE, "fake-real"))
        self.assertEqual(line(out, "REGISTERED"), "", out)
        self.assertIn("YADE's Real has 128 bits (float128); segforce supports only yade-double (64-bit Real)", line(out, "REPORT") or "", out)
        self.assertRegex(line(out, "REFUSED") or "", r"refuses to run: segforce ABI self-check failed")

    def test_shifted_field_does_not_compile_with_the_pins_on(self):
        r = subprocess.run(["cmake", "--build", BUILD, "--target", "segforce_pins_reject_shift_field"], capture_output=True, text=True)
        self.assertNotEqual(r.returncode, 0)
        self.assertIn("YADE 2023.02a yade-double layout: Sphere::radius", r.stdout + r.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
