"""Reachability maps: the reach sphere, the SO(3) grid, every reachable voxel proved by FK, nesting of
orientation maps, the grid's layout, save/load, the plot, the viewer's point cloud and `kinik reach`.

Coarse grids (0.15-0.3 m) keep it to seconds; the 0.05 m measurements are bench/reach.py's.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.errors import InvalidInputError
from kinik.reachmap import (ORIENTATION_TOL, POSITION_TOL, ReachabilityMap, _Checker, reach_sphere,
                           show_reachability, so3_grid)  # (show_reachability: deprecated)

# the papers' arm (/work/shared/REFERENCE.md): D1..D6, e2 and the wrist's d4, d5, d6 (m)
D1, D2, E2 = 0.2755, 0.4100, 0.0098
SA, S2A = math.sin(math.pi / 6), math.sin(math.pi / 3)
D4 = 0.2073 + SA / S2A * 0.0741
D5 = SA / S2A * 0.0741 + SA / S2A * 0.0741
D6 = SA / S2A * 0.0741 + 0.1600


@pytest.fixture(scope="module")
def kinova() -> kinik.Robot:
    return kinik.load("kinova_j2n6s300")


@pytest.fixture(scope="module")
def position_map(kinova) -> ReachabilityMap:
    return kinik.reachability(kinova, resolution=0.15)


@pytest.fixture(scope="module")
def orientation_map(kinova) -> ReachabilityMap:
    return kinik.reachability(kinova, resolution=0.15, orientations=4)


# ----------------------------------------------------------------------------- geometry
def test_reach_sphere_is_the_shoulder_and_the_link_lengths(kinova):
    centre, radius = reach_sphere(kinova)
    # joint 2 sits on joint 1's axis, D1 above the base: no joint moves it; the links after it sum to
    assert np.allclose(centre, [0, 0, D1], atol=1e-12)
    assert radius == pytest.approx(D2 + E2 + D4 + D5 + D6, abs=1e-4)  # (the URDF rounds d4..d6 to 1e-4)
    # every position the end effector takes lies inside, and the far ones come close to the sphere
    q = kinova.random_configurations(3000, rng=5)
    data = kinova.model.createData()
    fid = kinova.frame_id()
    d = []
    for qi in q:
        pin.forwardKinematics(kinova.model, data, qi)
        d.append(np.linalg.norm(pin.updateFramePlacement(kinova.model, data, fid).translation - centre))
    assert max(d) <= radius
    assert max(d) > 0.9 * radius


def test_so3_grid_rotations_deterministic_and_spread():
    R = so3_grid(500)
    assert R.shape == (500, 3, 3)
    assert np.allclose(np.einsum("kji,kjl->kil", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.array_equal(R, so3_grid(500))  # the same for the same K
    # Haar-uniform rotations average to 0 (E[R] = 0); a clumped set would not
    assert np.abs(R.mean(axis=0)).max() < 0.02
    # no two nearly equal: the smallest angle between two is near the spacing of 500 points on SO(3)
    tr = np.einsum("aij,bij->ab", R, R)
    np.fill_diagonal(tr, -1.0)
    closest = np.arccos(np.clip((tr.max(axis=1) - 1) / 2, -1, 1))
    assert closest.min() > 0.1
    assert so3_grid(0).shape == (0, 3, 3)


# ----------------------------------------------------------------------------- the position map
def test_every_reachable_voxel_carries_a_q_that_reaches_it(kinova, position_map):
    m = position_map
    reach = m.index > 0
    assert 0.5 < reach.sum() / (np.linalg.norm(m.centers - m.sphere_center, axis=1) <= m.sphere_radius).sum() < 1.0
    assert set(np.unique(m.index)) <= {0.0, 1.0}
    for i in np.flatnonzero(reach):
        q = m.q[i]
        assert kinova.within_limits(q, tol=1e-9)
        assert np.linalg.norm(kinova.fk(q).translation - m.centers[i]) <= POSITION_TOL
    assert np.isnan(m.q[~reach]).all() and np.isnan(m.manipulability[~reach]).all()
    # outside the reach sphere: 0, never solved (the solves are the sphere's voxels and the waves')
    outside = np.linalg.norm(m.centers - m.sphere_center, axis=1) > m.sphere_radius
    assert outside.any() and (m.index[outside] == 0).all()
    assert m.solves >= (~outside).sum()


def test_manipulability_is_yoshikawas(kinova, position_map):
    m = position_map
    for i in np.flatnonzero(m.index > 0)[::25]:
        J = kinova.jacobian(m.q[i])  # 6 x 6, local_world_aligned
        assert m.manipulability[i] == pytest.approx(math.sqrt(abs(np.linalg.det(J @ J.T))), rel=1e-9, abs=1e-15)


def test_checker_refuses_near_misses(kinova):
    check = _Checker(kinova, kinova.frame_id(), None)
    q = kinova.random_configurations(4, rng=2)
    T = np.array([kinova.fk(qi).homogeneous for qi in q])
    assert check.check(q, T[:, :3, 3].copy()).all() and check.check(q, T).all()
    off = T.copy()
    off[0, 0, 3] += 2 * POSITION_TOL  # 2e-5 m away
    off[1, :3, :3] = T[1, :3, :3] @ pin.exp3(np.array([0.0, 0.0, 2 * ORIENTATION_TOL]))  # 2e-5 rad off
    bad_q = q.copy()
    bad_q[2, 1] = kinova.upper[1] + 1e-6  # outside joint 2's limits (FK still reaches its own pose)
    off[2] = kinova.fk(bad_q[2]).homogeneous
    bad_q[3] = np.nan
    assert check.check(bad_q, off).tolist() == [False, False, False, False]
    assert check.check(q[:2], off[:2, :3, 3].copy()).tolist() == [False, True]  # a position target ignores R


def test_grid_layout_and_bounds(kinova):
    m = kinik.reachability(kinova, resolution=0.2, bounds=[(0.2, -0.1, 0.3), (0.8, 0.3, 0.5)])
    assert m.shape == (3, 2, 1) and m.centers.shape == (6, 3)
    assert np.allclose(m.bounds, [(0.2, -0.1, 0.3), (0.8, 0.3, 0.5)])
    g = m.grid()
    x, y, z = m.axes()
    assert np.allclose(x, [0.3, 0.5, 0.7]) and np.allclose(y, [0.0, 0.2]) and np.allclose(z, [0.4])
    for ix, iy, iz in np.ndindex(m.shape):
        i = np.flatnonzero(np.all(np.isclose(m.centers, [x[ix], y[iy], z[iz]]), axis=1))
        assert len(i) == 1 and g[ix, iy, iz] == m.index[i[0]]
    assert m.grid("q").shape == (3, 2, 1, 6)
    assert (m.index == 1).all()  # all of it well inside the Kinova's reach
    far = kinik.reachability(kinova, resolution=0.2, bounds=[(3, 3, 3), (3.4, 3.4, 3.4)])
    assert (far.index == 0).all() and far.solves == 0  # outside the sphere: no solve at all


def test_default_box_centres_the_base_on_a_voxel(position_map):
    m = position_map
    x, y, _ = m.axes()
    assert np.isclose(x, m.sphere_center[0]).any() and np.isclose(y, m.sphere_center[1]).any()
    assert (m.bounds[0] <= m.sphere_center - m.sphere_radius).all()
    assert (m.bounds[1] >= m.sphere_center + m.sphere_radius).all()


def test_frame_and_locked(kinova):
    box = [(0.1, -0.3, 0.1), (0.7, 0.3, 0.7)]
    locked = {"joint_1": 0.0}
    m = kinik.reachability(kinova, resolution=0.2, bounds=box, locked=locked)
    reach = m.index > 0
    assert reach.any()
    assert (m.q[reach, 0] == 0.0).all()
    for i in np.flatnonzero(reach):
        assert np.linalg.norm(kinova.fk(m.q[i]).translation - m.centers[i]) <= POSITION_TOL
    frame = "link_5"  # the wrist: a shorter arm
    m5 = kinik.reachability(kinova, resolution=0.2, bounds=box, frame=frame)
    assert m5.frame == frame
    reach5 = np.flatnonzero(m5.index > 0)
    assert len(reach5)
    for i in reach5:
        assert np.linalg.norm(kinova.fk(m5.q[i], frame).translation - m5.centers[i]) <= POSITION_TOL


# ----------------------------------------------------------------------------- orientations
def test_orientation_map_nests_in_the_position_map(position_map, orientation_map):
    m, o = position_map, orientation_map
    assert np.array_equal(o.centers, m.centers)
    assert len(o.orientations) == 4 and np.array_equal(o.orientations, so3_grid(4))
    assert np.array_equal(o.position_index, m.index)  # the same position map underneath (deterministic)
    assert not ((o.index > 0) & (m.index == 0)).any()  # nests
    assert o.reached.shape == (len(o.index), 4) and np.array_equal(o.index, o.reached.mean(axis=1))
    assert m.reached.shape == (len(m.index), 0)
    assert set(np.round(np.unique(o.index) * 4, 12)) <= {0.0, 1.0, 2.0, 3.0, 4.0}  # fractions of K = 4
    assert 0 < (o.index > 0).sum() < (m.index > 0).sum()  # some voxels reach no orientation
    assert (o.index < 1).sum() > (m.index < 1).sum()


# ----------------------------------------------------------------------------- files, pictures
def test_save_load_round_trips_exactly(orientation_map, tmp_path):
    path = orientation_map.save(tmp_path / "map")
    assert path.name == "map.npz"
    back = ReachabilityMap.load(path)
    for name in ("centers", "index", "q", "manipulability", "orientations", "bounds", "sphere_center",
                 "position_index", "reached"):
        a, b = getattr(orientation_map, name), getattr(back, name)
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), name
    for name in ("resolution", "shape", "robot", "frame", "sphere_radius", "solves", "time"):
        assert getattr(orientation_map, name) == getattr(back, name), name
    with pytest.raises(InvalidInputError, match="no such file"):
        ReachabilityMap.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(InvalidInputError, match="not a ReachabilityMap"):
        ReachabilityMap.load(tmp_path / "other.npz")


def test_plot_is_slices_with_a_colour_bar(orientation_map):
    import matplotlib.pyplot as plt

    fig = orientation_map.plot(heights=[0.3, 0.6])
    images = [ax for ax in fig.axes if ax.images]
    assert len(images) == 4  # two vertical slices through the base axis, two horizontal ones
    assert all(ax.get_xlabel().endswith("(m)") and ax.get_ylabel().endswith("(m)") for ax in images)
    bar = [ax for ax in fig.axes if not ax.images and "orientations" in ax.get_ylabel()]
    assert len(bar) == 1
    # the y = c slice shows the index of the voxels on that plane (unreachable: NaN, drawn grey)
    g = orientation_map.grid()
    iy = int(np.argmin(abs(orientation_map.axes()[1] - orientation_map.sphere_center[1])))
    shown = images[0].images[0].get_array()
    assert np.array_equal(np.ma.filled(shown, 0.0), np.where(g[:, iy, :] > 0, g[:, iy, :], 0.0).T)
    plt.close(fig)
    with pytest.raises(InvalidInputError, match="field"):
        orientation_map.plot(field="colour")


def test_bad_arguments_say_which(kinova):
    for bad in (0, -0.1, float("nan"), "0.1", True):
        with pytest.raises(InvalidInputError, match="resolution"):
            kinik.reachability(kinova, resolution=bad)
    for bad in (-1, 1.5, True):
        with pytest.raises(InvalidInputError, match="orientations"):
            kinik.reachability(kinova, resolution=0.3, orientations=bad)
    for bad in ([(0, 0, 0)], [(1, 0, 0), (0, 1, 1)], "box"):
        with pytest.raises(InvalidInputError, match="bounds"):
            kinik.reachability(kinova, resolution=0.3, bounds=bad)
    with pytest.raises(InvalidInputError, match="progress"):
        kinik.reachability(kinova, resolution=0.3, progress="yes")
    with pytest.raises(InvalidInputError, match="robot"):
        kinik.reachability("kinova", resolution=0.3)
    with pytest.raises(kinik.UnknownNameError):
        kinik.reachability(kinova, resolution=0.3, frame="no_such_frame")


def test_progress_counts_every_solve(kinova):
    seen = []
    m = kinik.reachability(kinova, resolution=0.3, progress=lambda done, total: seen.append((done, total)))
    assert seen and seen[-1][0] == seen[-1][1] == m.solves
    assert all(a <= b for a, b in seen)


# ----------------------------------------------------------------------------- viewer, CLI
def test_viewer_point_cloud_goes_into_save_html(kinova, position_map, tmp_path):
    pytest.importorskip("meshcat")
    from test_viewer import html_commands, no_stray_servers  # noqa: F401  (the autouse fixture: servers stopped)

    from kinik.viewer import Viewer

    viewer = Viewer(kinova, serve=False, verbose=False)
    try:
        assert viewer.show_reachability(position_map) == "reachability"
        html = viewer.save_html(tmp_path / "r.html").read_text()
    finally:
        viewer.close()
    clouds = [c for c in html_commands(html) if c.get("type") == "set_object"
              and c["path"].endswith("markers/reachability")]
    assert len(clouds) == 1
    obj = clouds[0]["object"]
    attrs = obj["geometries"][0]["data"]["attributes"]
    n = int((position_map.index > 0).sum())
    pos = np.frombuffer(attrs["position"]["array"].data, dtype=np.float32).reshape(-1, 3)
    col = np.frombuffer(attrs["color"]["array"].data, dtype=np.float32).reshape(-1, 3)
    assert pos.shape == (n, 3) and col.shape == (n, 3)
    assert np.allclose(pos, position_map.centers[position_map.index > 0], atol=1e-6)
    with pytest.raises(InvalidInputError, match="ReachabilityMap"):
        viewer.show_reachability("map")
    half = position_map.centers[:, 1] >= 0
    viewer = Viewer(kinova, serve=False, verbose=False)
    try:
        viewer.show_reachability(position_map, where=half, name="half")
        obj = viewer._scene["markers/half"][0].lower()  # what meshcat is sent
        with pytest.warns(DeprecationWarning, match="viewer.show_reachability"):
            assert show_reachability(viewer, position_map, where=half, name="old") == "old"
        old = viewer._scene["markers/old"][0].lower()["geometries"][0]["data"]["attributes"]
        new = obj["geometries"][0]["data"]["attributes"]
        assert all(old[k]["array"].data == new[k]["array"].data for k in ("position", "color"))  # the same cloud
    finally:
        viewer.close()
    assert obj["geometries"][0]["data"]["attributes"]["position"]["array"].data.__len__() == \
        4 * 3 * int((half & (position_map.index > 0)).sum())
    with pytest.raises(InvalidInputError, match="where"):
        viewer.show_reachability(position_map, where=half[:10])


def test_a_grid_too_big_for_memory_is_refused_before_it_is_made(kinova, monkeypatch):
    """resolution 1e-6 m over the Kinova's reach: about 1.9e6 voxels an edge, 7e18 in all; refused with the
    size it would take (the map's own arrays: 8 (6 + nq) + K + 1 bytes a voxel), before anything is allocated."""
    module = sys.modules["kinik.reachmap"]  # (kinik.reachability is the function)
    made = []
    monkeypatch.setattr(module, "_grid", lambda *a: made.append(a))  # (never reached)
    _, radius = reach_sphere(kinova)
    n = 2 * math.ceil(radius / 1e-6) + 1  # voxels an edge of the default box
    with pytest.raises(InvalidInputError) as err:
        kinik.reachability(kinova, resolution=1e-6)
    message = str(err.value)
    assert f"{n:,} x {n:,} x {n:,}" in message
    need = n ** 3 * (8 * (6 + kinova.nq) + 1)
    assert f"at least {need / 1e18:.3g} EB of memory" in message and "coarsen the resolution" in message
    assert made == []
    n = 2 * math.ceil(radius / 0.012) + 1
    assert n ** 3 < module.MAX_VOXELS and n ** 3 * (8 * (6 + kinova.nq) + 1) > 10**8
    monkeypatch.setattr(module, "_memory", lambda: 10**8)  # a machine of 100 MB: these voxels do not fit
    with pytest.raises(InvalidInputError, match="and 100 MB of memory here"):
        kinik.reachability(kinova, resolution=0.012)
    assert made == []


def test_cli_reach_writes_its_files(tmp_path, capsys):
    pytest.importorskip("meshcat")
    from test_viewer import no_stray_servers  # noqa: F401

    from kinik.cli import main

    assert main(["reach", "kinova_j2n6s300", "--resolution", "0.3", "--orientations", "2", "--out", str(tmp_path),
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "voxels" in out and "% reachable" in out and "mean index" in out and " s\n" in out
    for name in ("reachability.npz", "reachability.png", "reachability.html"):
        assert (tmp_path / name).stat().st_size > 1000, name
    m = ReachabilityMap.load(tmp_path / "reachability.npz")
    assert len(m.orientations) == 2 and m.resolution == 0.3


def test_unreachable_voxels_resist_a_patient_solver(kinova, position_map):
    """The map's "no" against kinik.solve with 50 restarts of 100 iterations on a sample (the full measurement,
    against RTB too, is bench/reach.py's)."""
    m = position_map
    inside = np.linalg.norm(m.centers - m.sphere_center, axis=1) <= m.sphere_radius
    no = np.flatnonzero(inside & (m.index == 0))
    rng = np.random.default_rng(7)
    found = 0
    for i in rng.choice(no, size=min(30, len(no)), replace=False):
        res = kinik.solve(kinova, m.centers[i], restarts=50, max_iter=100, rng=int(i))
        found += res.success and np.linalg.norm(kinova.fk(res.q).translation - m.centers[i]) <= POSITION_TOL
    assert found <= 1
