"""The public API's shape (issue 27): every solve-like function takes its options by keyword after
target / q0; the spellings of kinik 0.1 keep working for one release with a DeprecationWarning; IKResult
reads in four groups; no module hides behind a function of its own name."""

from __future__ import annotations

import inspect
import types

import numpy as np
import pytest

import kinik
from kinik import trajectory

Q0 = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])  # the papers' start (rad)
TARGET = (-0.2, 0.6, 0.4)  # m


def _viewer_methods():
    pytest.importorskip("meshcat", reason="the viewer extra is not installed")
    from kinik.viewer import Viewer

    return {
        "Viewer.show_target": (Viewer.show_target, ["self", "target"]),
        "Viewer.show_path": (Viewer.show_path, ["self", "points"]),
        "Viewer.show_plane": (Viewer.show_plane, ["self", "normal", "offset"]),
        "Viewer.show_points": (Viewer.show_points, ["self", "points", "colors"]),
        "Viewer.ee_points": (Viewer.ee_points, ["self", "q_path"]),
        "Viewer.play": (Viewer.play, ["self", "q_path"]),
        "Viewer.save_html": (Viewer.save_html, ["self", "filename", "q_path"]),
        "Viewer.static_html": (Viewer.static_html, ["self", "q_path"]),
        "Viewer.snapshot": (Viewer.snapshot, ["self", "q_path"]),
        "Viewer.set_camera": (Viewer.set_camera, ["self", "position", "target"]),
        "Viewer": (Viewer.__init__, ["self", "robot"]),
    }


SOLVE_LIKE = {
    "solve": (kinik.solve, ["robot", "target", "q0"]),
    "solve_many": (kinik.solve_many, ["robot", "targets", "q0"]),
    "solve_all": (kinik.solve_all, ["robot", "target", "q0"]),
    "trajectory.line": (trajectory.line, ["robot", "target", "q0"]),
    "trajectory.joint": (trajectory.joint, ["robot", "q_start", "q_end"]),
    "reachability": (kinik.reachability, ["robot"]),
}


@pytest.mark.parametrize("name", list(SOLVE_LIKE) + ["viewer"])
def test_options_are_keyword_only_after_target_and_q0(name):
    functions = _viewer_methods() if name == "viewer" else {name: SOLVE_LIKE[name]}
    for label, (f, positional) in functions.items():
        params = list(inspect.signature(f).parameters.values())
        assert [p.name for p in params if p.kind is not p.KEYWORD_ONLY] == positional, label
        assert all(p.kind is not p.VAR_POSITIONAL and p.kind is not p.VAR_KEYWORD for p in params), label
        assert len(params) > len(positional), label  # there are options, and they are keyword-only


def test_solve_with_the_options_of_0_1_by_position_warns_and_answers_the_same(kinova):
    keywords = dict(method="gauss-newton", residual="position", tol=1e-8, max_iter=None, restarts=0,
                    backend="pinocchio")
    new = kinik.solve(kinova, TARGET, Q0, **keywords)
    with pytest.warns(DeprecationWarning, match=r"solve\(\): passing method, residual, tol, max_iter, restarts.*"
                                                r"backend by position") as seen:
        old = kinik.solve(kinova, TARGET, Q0, "gauss-newton", "position", 1e-8, None, 0, None, None, None, None,
                          None, "reduced", False, "pinocchio")
    assert seen[0].filename == __file__
    np.testing.assert_array_equal(old.q, new.q)
    assert (old.iterations, old.message, old.backend) == (new.iterations, new.message, "pinocchio")
    with pytest.raises(TypeError, match="multiple values for argument 'method'"):
        kinik.solve(kinova, TARGET, Q0, "newton", method="newton")


def test_reachability_resolution_by_position_warns(kinova):
    box = [(0.2, -0.1, 0.3), (0.6, 0.3, 0.5)]
    new = kinik.reachability(kinova, resolution=0.2, bounds=box)
    with pytest.warns(DeprecationWarning, match="passing resolution by position"):
        old = kinik.reachability(kinova, 0.2, bounds=box)
    np.testing.assert_array_equal(old.index, new.index)


def test_viewer_option_by_position_warns(kinova):
    pytest.importorskip("meshcat", reason="the viewer extra is not installed")
    v = kinik.Viewer(kinova, serve=False, verbose=False)
    try:
        with pytest.warns(DeprecationWarning, match=r"show_target\(\): passing name by position"):
            assert v.show_target([0.1, 0.2, 0.3], "goal") == "goal"
    finally:
        v.close()


def test_ikresult_repr_shows_the_four_groups(kinova):
    res = kinik.solve(kinova, TARGET, q0=Q0, method="newton", restarts=0, backend="pinocchio")
    lines = repr(res).splitlines()
    assert len(lines) == 5, lines
    answer, q, errors, effort, details = lines
    assert answer == f"IKResult(success={res.success}, message={res.message!r},"
    np.testing.assert_allclose(np.array(eval(q.strip().removeprefix("q=").rstrip(","))), res.q, rtol=1e-3, atol=1e-4)
    assert f"error={res.error:.3g}" in errors and f"position_error={res.position_error:.3g} m" in errors
    assert f"iterations={res.iterations} ({res.iterations_total} over 1 start)" in effort and " ms" in effort
    assert details.strip() == "method='newton', residual='position', backend='pinocchio', path=0 iterates)"


def test_ikresult_keeps_every_field_name_of_0_1():
    # (in their order: positional construction keeps working; fields added since come after them)
    names = [f.name for f in __import__("dataclasses").fields(kinik.IKResult)][:17]
    assert names == ["q", "success", "iterations", "iterations_total", "error", "position_error",
                     "orientation_error", "path", "errors", "time", "method", "residual", "message", "starts",
                     "multipliers", "constraint_violation", "backend"]


def test_ikresult_time_leaves_out_the_setup_of_a_first_solve():
    robot = kinik.load("kinova_j2n6s300")
    robot2 = kinik.load("kinova_j2n6s300")  # (a new Robot: its seed table is read or built again)
    T = robot.fk(robot.random_configuration(5)).homogeneous
    first = kinik.solve(robot2, T)
    again = kinik.solve(robot2, T)
    assert first.setup_time > 0.0 and again.setup_time == 0.0
    assert first.success and again.success and first.iterations == again.iterations


def test_ikresult_documents_every_field_in_one_of_four_groups():
    doc = kinik.IKResult.__doc__
    for name in [f.name for f in __import__("dataclasses").fields(kinik.IKResult)]:
        assert f"\n        {name}: " in doc, name
    for group in ("The answer:", "The errors at q:", "The effort:", "The details:"):
        assert group in doc


def test_no_public_name_is_a_module_hiding_a_function_or_the_reverse():
    for name in kinik.__all__:
        value = getattr(kinik, name)
        if isinstance(value, types.ModuleType):
            assert value.__name__ == f"kinik.{name}", name  # a namespace, under its own name
            assert not callable(value)
        else:
            module = getattr(value, "__module__", "")
            assert module.startswith("kinik"), (name, module)
    assert callable(kinik.reachability) and isinstance(kinik.reachmap, types.ModuleType)
    assert kinik.trajectory.line is trajectory.line and kinik.Trajectory is trajectory.Trajectory


def test_an_unknown_option_is_an_unknown_option_error_naming_the_nearest(kinova):
    """Every function that takes options refuses a misspelt one as kinik.solve does: UnknownOptionError (a
    KinikError and a TypeError), naming the option meant and listing the valid ones."""
    T = kinova.fk(Q0)
    calls = {
        "solve": lambda **k: kinik.solve(kinova, T, **k),
        "solve_many": lambda **k: kinik.solve_many(kinova, [T], **k),
        "solve_all": lambda **k: kinik.solve_all(kinova, T, **k),
        "solve_all_many": lambda **k: kinik.solve_all_many(kinova, [T], **k),
        "trajectory.line": lambda **k: trajectory.line(kinova, TARGET, Q0, **k),
        "trajectory.joint": lambda **k: trajectory.joint(kinova, Q0, Q0, **k),
        "reachability": lambda **k: kinik.reachability(kinova, **k),
    }
    for name, call in calls.items():
        with pytest.raises(kinik.UnknownOptionError, match="did you mean 'frame'") as err:
            call(frames=None)
        assert isinstance(err.value, kinik.KinikError) and isinstance(err.value, TypeError), name
        assert "'frame'" in str(err.value).split("valid")[1], name  # (the list of valid options)
    with pytest.raises(kinik.UnknownOptionError, match="unknown kinik.load option 'locks' .did you mean 'lock'"):
        kinik.load("kinova_j2n6s300", locks={})
    pytest.importorskip("meshcat", reason="the viewer extra is not installed")
    viewer = kinik.Viewer(kinova, serve=False)
    with pytest.raises(kinik.UnknownOptionError, match="did you mean 'serve'"):
        kinik.Viewer(kinova, serv=False)
    with pytest.raises(kinik.UnknownOptionError, match="Viewer.show_target option 'radius'; valid .*'size'"):
        viewer.show_target(TARGET, radius=0.1)


def test_kinik_modules_are_attributes_of_a_fresh_import():
    """kinik.dh, kinik.paper, kinik.collision as the docs write them, in a fresh interpreter where nothing has
    imported them yet; `import kinik` still imports neither the viewer nor meshcat."""
    import subprocess
    import sys

    code = ("import sys, kinik; print(kinik.dh.parse_dh.__name__, kinik.paper.run.__name__, "
            "kinik.collision.Distance.__name__, 'kinik.viewer' in sys.modules, 'meshcat' in sys.modules); "
            "kinik.not_a_module")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["parse_dh", "run", "Distance", "False", "False"], done.stderr
    assert "AttributeError: module 'kinik' has no attribute 'not_a_module'" in done.stderr
