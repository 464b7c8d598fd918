"""Loaded by Python at start-up when this folder is on PYTHONPATH (test_selfcheck.py only): makes Debian's
yade-double claim a 128-bit Real, as a yade-float128 build would, to see segforce's self-check refuse it."""
import importlib.abc
import importlib.machinery
import sys


class _PatchConfig(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name != "yade.config":
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            module.highPrecisionBits, module.highPrecisionName = 128, "float128"

        spec.loader.exec_module = exec_module
        return spec


sys.meta_path.insert(0, _PatchConfig())
