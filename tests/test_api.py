import importlib
import pkgutil

import pytest

import ringsim


LAZY_PACKAGES = ("ringsim", "ringsim.design", "ringsim.sweep")


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_every_export_is_the_object_of_its_module_even_after_all_imports(package):
    # Import every submodule first: a submodule named like an exported function would replace
    # the function on the package (``ringsim.simulate`` once was the module, not the function).
    for info in pkgutil.walk_packages(ringsim.__path__, "ringsim."):
        if info.name != "ringsim.__main__":
            importlib.import_module(info.name)
    pkg = importlib.import_module(package)
    exported = [(module, name) for module, names in pkg._EXPORTS.items() for name in names]
    assert sorted(pkg.__all__) == sorted({"__version__"} & set(pkg.__all__)
                                         | {name for _, name in exported})
    for module, name in exported:
        assert getattr(pkg, name) is getattr(importlib.import_module(f"{package}.{module}"),
                                             name), f"{package}.{name}"
    assert callable(ringsim.simulate)


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_an_unknown_name_is_an_attribute_error_naming_the_package(package):
    pkg = importlib.import_module(package)
    with pytest.raises(AttributeError, match=f"module '{package}' has no attribute 'nope'"):
        pkg.nope
    assert not hasattr(pkg, "nope")


def test_dir_lists_the_public_api():
    import ringsim.design
    import ringsim.sweep

    assert {"simulate", "cooperative_gain", "sweep_table", "RingsimError"} <= set(dir(ringsim))
    assert {"cooperative_gain", "formation_grid"} <= set(dir(ringsim.design))
    assert {"run_sweep", "Axis"} <= set(dir(ringsim.sweep))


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
