"""kinik._compat: an option made keyword-only still takes its old positional value for one release, with a
DeprecationWarning that names it; the signature shows it keyword-only."""

import inspect
import warnings

import pytest

from kinik._compat import keyword_only


@keyword_only("b", "c")
def f(x, y=0, *, b=1, c=2, d=3):
    """A function with two positional parameters and three keyword-only options (d was never positional)."""
    return (x, y, b, c, d)


def test_the_signature_is_the_keyword_only_one():
    params = inspect.signature(f).parameters
    assert [p.name for p in params.values() if p.kind is p.KEYWORD_ONLY] == ["b", "c", "d"]
    assert f.__doc__.startswith("A function") and f.__name__ == "f"


def test_keyword_calls_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert f(1) == (1, 0, 1, 2, 3)
        assert f(1, 5, c=7, d=8) == (1, 5, 1, 7, 8)


def test_old_positional_calls_work_and_warn_naming_the_options():
    with pytest.warns(DeprecationWarning, match=r"passing b, c by position; write b=\.\.\., c=\.\.\.") as seen:
        assert f(1, 5, 6, 7) == (1, 5, 6, 7, 3)
    assert seen[0].filename == __file__  # the warning points at the caller's line
    with pytest.warns(DeprecationWarning, match="passing b by position"):
        assert f(1, 5, 6, d=9) == (1, 5, 6, 2, 9)


def test_too_many_or_repeated_arguments_are_type_errors():
    with pytest.raises(TypeError, match="at most 4 positional arguments"):
        f(1, 2, 3, 4, 5)
    with pytest.raises(TypeError, match="multiple values for argument 'b'"):
        f(1, 2, 3, b=4)


def test_only_keyword_only_parameters_can_be_listed():
    with pytest.raises(TypeError, match="'y' is not a keyword-only parameter"):
        keyword_only("y")(f.__wrapped__)


def test_a_moved_module_reads_from_its_new_home_with_a_warning():
    import sys

    import kinik
    import kinik.reachmap

    with pytest.warns(DeprecationWarning, match="kinik.reachability is kinik.reachmap now") as seen:
        from kinik.reachability import ReachabilityMap, reach_sphere
    assert seen[0].filename == __file__
    assert ReachabilityMap is kinik.reachmap.ReachabilityMap and reach_sphere is kinik.reachmap.reach_sphere
    assert callable(kinik.reachability) and kinik.reachability is kinik.reachmap.reachability  # still the function
    assert sys.modules["kinik.reachability"] is not kinik.reachmap
    with pytest.raises(AttributeError):
        sys.modules["kinik.reachability"].no_such_name


def test_the_version_is_the_package_s_and_the_deprecations_name_its_release():
    """pyproject's version is kinik.__version__, and the deprecation warnings name its release (major.minor)."""
    import tomllib
    from pathlib import Path

    import kinik
    from kinik import _compat

    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    assert project["version"] == kinik.__version__
    assert ".".join(kinik.__version__.split(".")[:2]) == _compat.DEPRECATED_IN
    assert float(_compat.REMOVED_IN) > float(_compat.DEPRECATED_IN)
