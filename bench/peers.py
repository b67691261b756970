"""Adapters: one small class per IK solver, all driven the same way by `bench.ik`.

Every adapter has

    setup(robot, start, budget, seed)   untimed: build models, check FK, calibrate
    prepare(T)                          untimed: the target (a pinocchio.SE3) in the peer's own form
    solve(prepared) -> Attempt          TIMED: one IK call, restarts included, within the budget

`Attempt.q` is what the solver returned: kinik's q (size nq), or one value per
joint (size nv) for the peers that work in plain angles; the harness converts
and checks it itself (`bench.ik.Checker`). `Attempt.claimed` is the solver's
own verdict, recorded only to show how often it is wrong.

A peer that cannot be imported or set up raises `PeerUnavailable`; the harness
reports it as such, it is never silently dropped.
"""

from __future__ import annotations

import io
import re
import time
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

__all__ = [
    "Attempt",
    "Peer",
    "PeerUnavailable",
    "KinikPeer",
    "kinik_rows",
    "DEFAULT_ROW",
    "SE3_ROW",
    "RTBPeer",
    "TracIKPeer",
    "PinkPeer",
    "IkpyPeer",
    "PEER_GROUPS",
    "KINIK_METHODS",
    "make_peers",
    "urdf_chain",
]

#: every kinik method gets its own row
KINIK_METHODS = ("levenberg-marquardt", "gauss-newton", "newton", "newton-raphson")
#: kinik as a user calls it: kinik.solve(robot, T), every argument at its default, T a 4x4 numpy array, GC on
DEFAULT_ROW = "kinik.solve(robot, T), T 4x4 (defaults)"
SE3_ROW = "kinik.solve(robot, T), T pinocchio.SE3 (defaults)"

FK_TOL = 1e-9  # a peer's FK must match Pinocchio's to this, or its numbers mean nothing


class PeerUnavailable(Exception):
    """The peer is not installed, or could not be set up for this robot (the message says why)."""


@dataclass
class Attempt:
    q: np.ndarray | None  # what the solver returned (None: nothing)
    claimed: bool  # the solver's own success flag
    iterations: int | None = None  # iterations of the winning run (None: the peer does not say)
    iterations_total: int | None = None  # all iterations of the call, restarts included


@dataclass
class Peer:
    """Base class. `name` is the row label; `settings` is what the report prints about it."""

    name: str = "peer"
    settings: dict = field(default_factory=dict)
    max_targets: int | None = None  # a slow peer may be run on the first few targets only

    def setup(self, robot, start: np.ndarray, budget: float, seed: int) -> None:
        raise NotImplementedError

    def prepare(self, T: pin.SE3):
        return T

    def solve(self, target) -> Attempt:
        raise NotImplementedError


# --------------------------------------------------------------------------- URDF helpers
def _urdf_root(path: str) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except (OSError, ET.ParseError, TypeError) as err:
        raise PeerUnavailable(f"cannot read the robot's URDF {path!r}: {err}") from None


def urdf_chain(path: str, end: str) -> list[tuple[str, str, str]]:
    """(joint name, parent link, joint type) from the URDF's root link down to link `end`."""
    root = _urdf_root(path)
    parent_of = {}
    for j in root.findall("joint"):
        parent_of[j.find("child").get("link")] = (j.get("name"), j.find("parent").get("link"), j.get("type"))
    if end not in {link.get("name") for link in root.findall("link")}:
        raise PeerUnavailable(f"end-effector {end!r} is not a link of {path}")
    chain, link = [], end
    while link in parent_of:
        chain.append(parent_of[link])
        link = parent_of[link][1]
    return chain[::-1]


def urdf_root_link(path: str, end: str) -> str:
    chain = urdf_chain(path, end)
    return chain[0][1] if chain else end


def urdf_without_geometry(path: str) -> str:
    """The URDF text with <visual> and <collision> removed (no mesh lookups, no package:// paths)."""
    root = _urdf_root(path)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for elem in link.findall(tag):
                link.remove(elem)
    return ET.tostring(root, encoding="unicode")


def strip_soft_limits(text: str) -> str:
    """Remove <safety_controller .../>: TRAC-IK (pytracik) otherwise reads the soft limits as 0."""
    return re.sub(r"<safety_controller\b[^>]*?(/>|>.*?</safety_controller>)", "", text, flags=re.S)


def _need_urdf(robot) -> str:
    if not robot.source or not str(robot.source).endswith(".urdf"):
        raise PeerUnavailable(f"robot {robot.name!r} has no URDF file (source={robot.source!r}); peers need one")
    return str(robot.source)


def _angles_of(robot, q: np.ndarray) -> np.ndarray:
    return q if robot.nq == robot.nv else robot.angles_from_q(q)


def _check_fk(peer: str, robot, fk_angles, rng: np.random.Generator) -> float:
    """Compare a peer's FK (a function of plain angles -> 4x4) with Pinocchio's at random q; raise if off."""
    worst = 0.0
    for _ in range(3):
        q = robot.random_configuration(rng)
        ours = robot.fk(q).homogeneous
        theirs = np.asarray(fk_angles(_angles_of(robot, q)), dtype=float)
        worst = max(worst, float(np.abs(theirs - ours).max()))
    if not worst <= FK_TOL:
        raise PeerUnavailable(
            f"{peer}'s FK differs from Pinocchio's by {worst:.3g} at random q (joint order or end frame differ); "
            "comparing would be meaningless"
        )
    return worst


def _se3_error(M: np.ndarray, T: pin.SE3) -> float:
    """||log6(M^-1 T)|| for a 4x4 M (a peer's own FK)."""
    return float(np.linalg.norm(pin.log6(pin.SE3(M[:3, :3], M[:3, 3]).actInv(T)).vector))


# --------------------------------------------------------------------------- kinik
class KinikPeer(Peer):
    """kinik.solve(robot, T, **kwargs): exactly the keyword arguments given, nothing else.

    With no kwargs this is the default call, `kinik.solve(robot, T)`. Two kwargs values are
    placeholders, filled in at set-up: q0="start" (the benchmark's start, as every peer gets)
    and timeout="budget" (the benchmark's budget, TRAC-IK's protocol); rng="generator" passes one
    numpy Generator seeded `seed` for the whole row. `target` is how T is handed over: "4x4" (a
    numpy array, how most users hold poses) or "se3" (a pinocchio.SE3). `gc=False` turns the
    garbage collector off around the timed calls (a speed setting: its own labelled row).
    """

    def __init__(self, label: str = DEFAULT_ROW, target: str = "4x4", gc: bool = True, **kwargs):
        super().__init__(name=label)
        if target not in ("4x4", "se3"):
            raise ValueError(f"target must be '4x4' or 'se3', got {target!r}")
        self.target, self.gc, self.kwargs_asked = target, gc, kwargs

    def setup(self, robot, start, budget, seed):
        try:
            import kinik
        except ImportError as err:  # pragma: no cover - kinik is this repo
            raise PeerUnavailable(f"kinik is not importable: {err}") from None
        self.robot = robot
        self._solve = kinik.solve
        fill = {"start": start, "budget": budget, "generator": np.random.default_rng(seed)}
        self.kwargs = {k: (fill[v] if isinstance(v, str) and v in fill and k in ("q0", "timeout", "rng") else v)
                       for k, v in self.kwargs_asked.items()}
        if self.kwargs.get("q0") is None:
            robot.seed_table()  # built once per robot (about 0.5 s) on the first seeded solve: untimed here
        # the kernel compiled (a cold cache) or loaded before timing: else the first solves run on the
        # Pinocchio path while it compiles in the background
        from kinik.compiled import compile_kernels
        compile_kernels(robot)
        self.settings = {"call": self.call(), "T": "numpy 4x4 (float64, C order)" if self.target == "4x4"
                         else "pinocchio.SE3", "garbage collector": "on" if self.gc else "OFF"}

    def call(self) -> str:
        """The call as a user writes it (placeholders by name)."""
        args = ", ".join(f"{k}={v}" if k in ("q0", "timeout", "rng") and isinstance(v, str) else f"{k}={v!r}"
                         for k, v in self.kwargs_asked.items())
        return f"kinik.solve(robot, T{', ' + args if args else ''})"

    def prepare(self, T):
        return np.array(T.homogeneous, dtype=float, order="C") if self.target == "4x4" else T

    def solve(self, T):
        res = self._solve(self.robot, T, **self.kwargs)
        return Attempt(res.q, bool(res.success), res.iterations, res.iterations_total)


def kinik_rows() -> list[KinikPeer]:
    """kinik's rows: the default call (4x4, SE3), then each setting that changes its speed or its success,
    one at a time, then every method from the benchmark's start with the budget spent on restarts."""
    budget = dict(timeout="budget", restarts=10**6)  # TRAC-IK's protocol: restarts until the budget is spent
    rows = [
        KinikPeer(DEFAULT_ROW),
        KinikPeer(SE3_ROW, target="se3"),
        KinikPeer("kinik.solve(robot, T, timeout=budget, restarts=10**6), T 4x4", **budget),
        KinikPeer("kinik.solve(robot, T), T 4x4, GC off", gc=False),
    ]
    for m in KINIK_METHODS:
        rows.append(KinikPeer(f"kinik {m} from start, budget", q0="start", method=m, rng="generator", **budget))
    rows.append(KinikPeer("kinik newton (matrix residual) from start, budget", q0="start", method="newton",
                          residual="matrix", rng="generator", **budget))
    return rows


# --------------------------------------------------------------------------- Robotics Toolbox
class RTBPeer(Peer):
    """Robotics Toolbox for Python's C++ solvers on an ETS built once from the same URDF.

    Its `tol` bounds E = 1/2 e^T e (e: the angle-axis pose error), not |e|; tol = 5e-13 means
    |e| < 1e-6, safely inside the benchmark's 1e-5 (with its default 1e-6 its "success" is
    mostly false). No timeout: `slimit` searches of `ilimit` iterations, slimit calibrated at
    setup so that a search that never converges costs about the budget.
    """

    def __init__(self, method: str = "LM", tol: float = 5e-13, ilimit: int = 30, slimit: int | None = None,
                 joint_limits: bool = True):
        super().__init__(name=f"rtb ik_{method}")
        self.method, self.tol, self.ilimit, self.slimit, self.joint_limits = method, tol, ilimit, slimit, joint_limits

    def setup(self, robot, start, budget, seed):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                import roboticstoolbox  # noqa: F401
                from roboticstoolbox.models.URDF.URDFRobot import URDF_file  # noqa: F401
        except ImportError as err:
            raise PeerUnavailable(f"roboticstoolbox-python is not installed ({err}); pip install -e '.[bench]'") from None
        self.ets = rtb_ets(robot)
        if self.ets.n != robot.nv:
            raise PeerUnavailable(f"RTB's chain to {robot.ee!r} has {self.ets.n} joints, kinik's robot {robot.nv}")
        self.fk_error = _check_fk("RTB", robot, lambda a: self.ets.fkine(a).A, np.random.default_rng(seed + 1))
        self.q0 = _angles_of(robot, start)
        self._ik = getattr(self.ets, f"ik_{self.method}")
        if self.slimit is None:  # calibrate: time searches that cannot converge (a target 10 m away)
            far = np.eye(4)
            far[:3, 3] = robot.fk(start).translation + [10.0, 0.0, 0.0]
            probe = 20
            self._ik(far, q0=self.q0, ilimit=self.ilimit, slimit=probe, tol=self.tol, joint_limits=self.joint_limits)
            best = min(_time_once(lambda: self._ik(far, q0=self.q0, ilimit=self.ilimit, slimit=probe, tol=self.tol,
                                                   joint_limits=self.joint_limits)) for _ in range(5))
            self.slimit = max(1, int(budget / (best / probe)))
            self.search_us = best / probe * 1e6
        self.settings = {"method": f"ik_{self.method}", "tol (1/2|e|^2)": self.tol, "ilimit": self.ilimit,
                         "slimit": self.slimit, "joint_limits": self.joint_limits, "q0": "start",
                         "us per failing search": round(getattr(self, "search_us", float("nan")), 1),
                         "fk error vs pinocchio": self.fk_error}

    def prepare(self, T):
        return np.ascontiguousarray(T.homogeneous)

    def solve(self, Tep):
        s = self._ik(Tep, q0=self.q0, ilimit=self.ilimit, slimit=self.slimit, tol=self.tol,
                     joint_limits=self.joint_limits)
        return Attempt(s.q, bool(s.success), None, int(s.iterations))


def _time_once(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def rtb_ets(robot):
    """RTB's ETS from kinik's robot's URDF (geometry stripped), root link to robot.ee."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import roboticstoolbox as rtb
        from roboticstoolbox.models.URDF.URDFRobot import URDF_file

        path = _need_urdf(robot)
        elinks, name, _ = URDF_file(io.StringIO(urdf_without_geometry(path)))
        model = rtb.Robot(elinks, name=name)
        try:
            return model.ets(end=robot.ee)
        except Exception as err:  # RTB raises plain ValueError/TypeError for an unknown link
            raise PeerUnavailable(f"RTB cannot build the chain to {robot.ee!r}: {err}") from None


# --------------------------------------------------------------------------- TRAC-IK
class TracIKPeer(Peer):
    """TRAC-IK (KDL + NLopt SQP racing in two threads) through pytracik, its own 5 ms timeout.

    TRAC-IK's eps bounds each of the 6 twist components (|e_i| < eps), so eps = 1e-5 accepts
    poses whose ||e|| is up to 2.45e-5; the default row passes eps = 1e-5/sqrt(6), which
    implies ||e|| < 1e-5.
    """

    def __init__(self, eps: float = 1e-5 / np.sqrt(6), label: str | None = None, solve_type: str = "Speed"):
        super().__init__(name=label or "tracik")
        self.eps, self.solve_type = eps, solve_type

    def setup(self, robot, start, budget, seed):
        try:
            import pytracik
        except ImportError as err:
            raise PeerUnavailable(f"pytracik is not installed ({err}); pip install -e '.[bench]'") from None
        self._pt = pytracik
        path = _need_urdf(robot)
        if robot.nq != robot.nv:
            raise PeerUnavailable("continuous joints: TRAC-IK's angles would need unwrapping (not done here)")
        text = strip_soft_limits(urdf_without_geometry(path))
        base = urdf_root_link(path, robot.ee)
        self.solver = pytracik.TRAC_IK(base, robot.ee, text, float(budget), float(self.eps),
                                       getattr(pytracik.SolveType, self.solve_type))
        if pytracik.get_num_joints(self.solver) != robot.nv:
            raise PeerUnavailable(f"TRAC-IK's chain {base}->{robot.ee} has {pytracik.get_num_joints(self.solver)} joints")
        # its URDF reader keeps the limits as float32 (-2.8973 -> -2.89730000496): give it the exact ones
        pytracik.set_joint_limits(self.solver, list(robot.lower), list(robot.upper))
        self.fk_error = _check_fk("TRAC-IK", robot, lambda a: pytracik.fk(self.solver, a), np.random.default_rng(seed + 2))
        self.seed_q = np.ascontiguousarray(start, dtype=float)
        self.settings = {"eps (per twist component)": self.eps, "timeout": budget, "solve_type": self.solve_type,
                         "base": base, "seed": "start", "soft limits": "stripped", "fk error vs pinocchio": self.fk_error}

    def prepare(self, T):
        quat = pin.Quaternion(T.rotation)
        x, y, z = T.translation
        return (float(x), float(y), float(z), quat.x, quat.y, quat.z, quat.w)

    def solve(self, target):
        r = self._pt.ik(self.solver, self.seed_q, *target)
        ok = r[0] >= 0
        return Attempt(np.asarray(r[1:], dtype=float) if ok else None, bool(ok), None, None)


# --------------------------------------------------------------------------- pink
class PinkPeer(Peer):
    """pin-pink: a FrameTask, QP (daqp) differential IK steps with dt = 1, iterated to convergence.

    Restarts from random q within limits while the budget lasts; a run gives up after
    `max_iter` steps or when its error stops falling.
    """

    def __init__(self, solver: str = "daqp", max_iter: int = 40, tol: float = 1e-6):
        super().__init__(name="pink")
        self.qp, self.max_iter, self.tol = solver, max_iter, tol

    def setup(self, robot, start, budget, seed):
        try:
            import pink
            import qpsolvers
            from pink.limits import ConfigurationLimit
            from pink.tasks import FrameTask
        except ImportError as err:
            raise PeerUnavailable(f"pin-pink is not installed ({err}); pip install -e '.[bench]'") from None
        if self.qp not in qpsolvers.available_solvers:
            raise PeerUnavailable(f"qpsolvers has no {self.qp!r} (available: {qpsolvers.available_solvers})")
        from pink.exceptions import NoSolutionFound

        self._pink, self._no_solution = pink, NoSolutionFound
        self.robot, self.start, self.budget = robot, start, budget
        self.rng = np.random.default_rng(seed)
        self.task = FrameTask(robot.ee, position_cost=1.0, orientation_cost=1.0)
        self.limits = [ConfigurationLimit(robot.model)]
        self.settings = {"qp solver": self.qp, "dt": 1.0, "limits": "ConfigurationLimit (gain 0.5)",
                         "task": "FrameTask(cost 1, 1)", "tol (||log6||)": self.tol,
                         "max iterations per run": self.max_iter, "restarts": "random q within limits"}

    def solve(self, T):
        pink, task, model = self._pink, self.task, self.robot.model
        deadline = time.perf_counter() + self.budget
        task.set_target(T)
        q, total = self.start.copy(), 0
        while True:
            conf = pink.Configuration(model, self.robot.data, q, copy_data=False)
            best, bad, it = np.inf, 0, 0
            for it in range(1, self.max_iter + 1):
                try:
                    v = pink.solve_ik(conf, [task], 1.0, solver=self.qp, limits=self.limits, safety_break=False)
                except self._no_solution:  # the QP is infeasible (e.g. q on a limit): this run is over
                    break
                conf.integrate_inplace(v, 1.0)
                total += 1
                err = float(np.linalg.norm(task.compute_error(conf)))
                if err < self.tol:
                    return Attempt(conf.q.copy(), True, it, total)
                bad = bad + 1 if err > 0.5 * best else 0
                best = min(best, err)
                if bad >= 3 or time.perf_counter() > deadline:
                    break
            if time.perf_counter() > deadline:
                return Attempt(conf.q.copy(), False, it, total)
            q = self.robot.random_configuration(self.rng)


# --------------------------------------------------------------------------- ikpy
class IkpyPeer(Peer):
    """ikpy: scipy least_squares on its own FK (orientation_mode "all"), random restarts within the budget.

    One ikpy call takes longer than the 5 ms budget, so every solve gets at least one call
    (the budget is checked between calls) and ikpy runs on the first `max_targets` targets.
    """

    def __init__(self, max_targets: int | None = 100, tol: float = 1e-6):
        super().__init__(name="ikpy", max_targets=max_targets)
        self.tol = tol

    def setup(self, robot, start, budget, seed):
        try:
            from ikpy.chain import Chain
        except ImportError as err:
            raise PeerUnavailable(f"ikpy is not installed ({err}); pip install -e '.[bench]'") from None
        path = _need_urdf(robot)
        if robot.nq != robot.nv:
            raise PeerUnavailable("continuous joints: not mapped for ikpy here")
        chain = urdf_chain(path, robot.ee)
        if not chain:
            raise PeerUnavailable(f"{robot.ee!r} is the URDF's root link: no chain for ikpy")
        # the whole path, root link, joint, link, ..., joint, end link: ikpy follows no other branch
        links_after = [c[1] for c in chain[1:]] + [robot.ee]
        elements = [chain[0][1]]
        for (joint, _, _), link in zip(chain, links_after):
            elements += [joint, link]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            probe = Chain.from_urdf_file(path, base_elements=elements)
            mask = [link.joint_type != "fixed" for link in probe.links]
            self.chain = Chain.from_urdf_file(path, base_elements=elements, active_links_mask=mask)
        self.full0 = np.zeros(len(self.chain.links))
        if sum(mask) != robot.nv:
            raise PeerUnavailable(f"ikpy's chain has {sum(mask)} active joints, kinik's robot {robot.nv}")
        to_full = lambda a: self.chain.active_to_full(a, self.full0)  # noqa: E731
        self.fk_error = _check_fk("ikpy", robot, lambda a: self.chain.forward_kinematics(to_full(a)),
                                  np.random.default_rng(seed + 3))
        self.robot, self.start, self.budget = robot, start, budget
        self.rng = np.random.default_rng(seed)
        self.settings = {"optimizer": "least_squares (scipy)", "orientation_mode": "all", "tol (ikpy)": 1e-10,
                         "accept": f"||log6|| < {self.tol} on ikpy's FK", "restarts": "random q within limits",
                         "targets": f"first {self.max_targets}", "fk error vs pinocchio": self.fk_error}

    def prepare(self, T):
        return (T, np.ascontiguousarray(T.homogeneous))

    def solve(self, target):
        T, M = target
        chain, deadline = self.chain, time.perf_counter() + self.budget
        q = self.start
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            while True:
                full = chain.inverse_kinematics_frame(M, initial_position=chain.active_to_full(q, self.full0),
                                                      orientation_mode="all", tol=1e-10)
                if _se3_error(chain.forward_kinematics(full), T) < self.tol:
                    return Attempt(chain.active_from_full(full), True, None, None)
                if time.perf_counter() > deadline:
                    return Attempt(chain.active_from_full(full), False, None, None)
                q = self.robot.random_configuration(self.rng)


# --------------------------------------------------------------------------- registry
PEER_GROUPS = {
    "kinik": kinik_rows,
    "rtb": lambda: [RTBPeer("LM"), RTBPeer("NR"), RTBPeer("GN")],
    "tracik": lambda: [TracIKPeer(), TracIKPeer(eps=1e-5, label="tracik eps=1e-5")],
    "pink": lambda: [PinkPeer()],
    "ikpy": lambda: [IkpyPeer()],
}


def make_peers(names: list[str]) -> list[Peer]:
    """Adapters for the given groups (kinik first, whatever the order asked)."""
    unknown = [n for n in names if n not in PEER_GROUPS]
    if unknown:
        raise ValueError(f"unknown peer(s) {unknown}; choose from {', '.join(PEER_GROUPS)}")
    order = sorted(dict.fromkeys(names), key=lambda n: n != "kinik")
    return [p for n in order for p in PEER_GROUPS[n]()]
