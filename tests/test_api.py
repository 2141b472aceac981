import importlib
import pkgutil

import ringsim


def test_every_export_is_the_object_of_its_module_even_after_all_imports():
    # Import every submodule first: a submodule named like an exported function would replace
    # the function on the package (``ringsim.simulate`` once was the module, not the function).
    for info in pkgutil.walk_packages(ringsim.__path__, "ringsim."):
        if info.name != "ringsim.__main__":
            importlib.import_module(info.name)
    for name in ringsim.__all__:
        if name == "__version__":
            continue
        module = importlib.import_module(f"ringsim.{ringsim._WHERE[name]}")
        assert getattr(ringsim, name) is getattr(module, name), name
    assert callable(ringsim.simulate)


def test_dir_lists_the_public_api():
    assert {"simulate", "cooperative_gain", "sweep_table", "RingsimError"} <= set(dir(ringsim))


def test_version_is_the_installed_one_and_costs_nothing_until_asked():
    import subprocess
    import sys
    from importlib import metadata

    code = ("import sys, ringsim; before = 'importlib.metadata' in sys.modules; "
            "print(before, ringsim.__version__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", metadata.version("ringsim")]
    cli = subprocess.run([sys.executable, "-m", "ringsim", "--version"], capture_output=True,
                         text=True)
    assert cli.returncode == 0 and cli.stdout == f"ringsim {metadata.version('ringsim')}\n"
