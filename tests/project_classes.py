"""The dataclasses the project defines: every module of hsv_casadi/, allocation/, trim/ and sims/ imported."""
import dataclasses
import importlib
import inspect
import pkgutil

PACKAGES = ("hsv_casadi", "allocation", "trim", "sims")


def project_dataclasses() -> dict:
    """``{"module.Class": class}`` of every dataclass defined (not only imported) in the four packages."""
    found = {}
    for pkg in PACKAGES:
        for info in pkgutil.walk_packages(importlib.import_module(pkg).__path__, pkg + "."):
            if info.name.endswith("__main__"):
                continue  # runs the CLI
            mod = importlib.import_module(info.name)
            for obj in vars(mod).values():
                if inspect.isclass(obj) and dataclasses.is_dataclass(obj) and obj.__module__ == mod.__name__:
                    found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return found
