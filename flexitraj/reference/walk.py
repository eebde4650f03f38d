"""The reference of a walk: its phases, each on its own grid and over its own model.

A :class:`WalkReference` holds, per phase (:class:`~flexitraj.ocp.tasks.walk.Phase`), the
solved link motion ``q°, v°, a°`` at the phase's collocation points (Hermite–Simpson: a C³
spline in single support, C² in double support, the jerk continuous through every switch
off the LE joints), the extra variables (ZMP°,
the second foot's wrench in double support, the motor side of an elastic reference) and the
model it was solved on (rooted at the phase's stance sole). :meth:`sample` evaluates the
motion at any instants of the walk; :meth:`contacts` the wrench, centre of pressure and
position of each foot and the ZMP°, in the world frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexitraj.model.dynamics import total_wrench, zmp_from_wrench


@dataclass
class PhaseSolution:
    """One phase of a :class:`WalkReference`."""

    phase: object
    """The :class:`~flexitraj.ocp.tasks.walk.Phase`."""
    colloc: object
    """Its :class:`~flexitraj.ocp.transcription.Collocation` (local time ``0 .. T``)."""
    values: dict
    """``{"q" | "v" | "a" | "e": (rows, n_points)}``, physical."""
    model: object
    """The :class:`~flexitraj.ElasticModel` it was solved on (rooted at its stance sole;
    in double support with the other sole's wrench as ``F``)."""
    other_sole: str
    """The other sole's point name."""


@dataclass
class WalkReference:
    """A walk's reference (see the module docstring)."""

    kind: str
    """``"rigid"`` or ``"elastic"``."""
    status: str
    success: bool
    phases: list
    """:class:`PhaseSolution` per phase, in time order."""
    joint_names: tuple
    stats: dict = field(default_factory=dict)
    elasticity_estimate: float = np.inf

    @property
    def duration(self) -> float:
        return float(self.phases[-1].phase.t1)

    @property
    def motor_names(self) -> tuple:
        """The AE and AR joints (order of ``theta``, ``u``)."""
        return tuple(self.phases[0].model.motor_names)

    def phase_table(self) -> list[dict]:
        """Per phase: ``kind``, ``stance``, ``t0``, ``t1`` [s], ``root_at``,
        ``other_from``, ``other_to`` (world [m], lists) and ``intervals``."""
        return [{"kind": ps.phase.kind, "stance": ps.phase.stance, "t0": float(ps.phase.t0),
                 "t1": float(ps.phase.t1), "root_at": [float(x) for x in ps.phase.root_at],
                 "other_from": [float(x) for x in ps.phase.other_from],
                 "other_to": [float(x) for x in ps.phase.other_to],
                 "intervals": int(ps.colloc.N)} for ps in self.phases]

    def summary_json(self) -> dict:
        """The JSON summary of a saved walk (``meta.json``)."""
        st = self.stats or {}
        return {"kind": self.kind, "status": self.status, "success": bool(self.success),
                "duration": self.duration, "walk": True, "phases": self.phase_table(),
                "stats": {k: st[k] for k in ("iterations", "objective", "solve_time",
                                             "nlp_build_time", "max_violation",
                                             "worst_constraint", "variables", "constraints",
                                             "intervals", "steps") if k in st}}

    @property
    def switches(self) -> np.ndarray:
        """The instants [s] between phases."""
        return np.array([p.phase.t1 for p in self.phases[:-1]])

    def phase_index(self, t) -> np.ndarray:
        """Phase of each instant ``t`` (the later phase at a switch)."""
        t = np.atleast_1d(np.asarray(t, float))
        starts = np.array([p.phase.t0 for p in self.phases])
        return np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.phases) - 1)

    def sample(self, t) -> dict:
        """``{"q", "v", "a", "jerk": (m, n), "phase": (m,)}`` at the instants ``t`` [s]."""
        t = np.atleast_1d(np.asarray(t, float))
        k = self.phase_index(t)
        out = self._by_phase(t, k, motor=False)
        out["phase"] = k
        return out

    def motor(self, t) -> dict:
        """The motor side at the instants ``t``: ``{"xi", "load": (m, n) over
        joint_names; "theta", "dtheta", "ddtheta", "u": (m, nu) over motor_names}``.

        Rigid: ``theta = q``, ``u = I a + B v + S P`` with the load ``P`` of the phase's
        model (in double support with the other sole's wrench interpolated). Elastic: the
        NLP's motor side (deflections ``xi`` and their rates ``dxi``, from its ``ddxi``, and
        loads ``p``, ``pd`` of the AE joints at the collocation points,
        ``MotorSide.deflections``) as cubic Hermite interpolants: ``xi`` through ``dxi``,
        ``p`` through ``pd``; then eq. 16. Every
        quantity is continuous through the switches (the links of the walk's NLP)."""
        t = np.atleast_1d(np.asarray(t, float))
        return self._by_phase(t, self.phase_index(t), motor=True)

    def _by_phase(self, t, k, *, motor: bool) -> dict:
        """:meth:`local` of each instant's phase ``k``, gathered in time order."""
        out = None
        for i in np.unique(k):
            sel = k == i
            part = self.local(int(i), t[sel] - self.phases[i].phase.t0, motor=motor)
            if out is None:
                out = {key: np.zeros((t.size,) + val.shape[1:]) for key, val in part.items()}
            for key, val in part.items():
                out[key][sel] = val
        return out

    @staticmethod
    def _other_wrench(ps, tl) -> np.ndarray:
        """The other sole's wrench (m, 6) of a double support at its local times ``tl``:
        the NLP's values, linear between the collocation points."""
        return np.stack([np.interp(tl, ps.colloc.t, ps.values["e"][2 + r]) for r in range(6)],
                        axis=1)

    def local(self, i: int, tl, *, motor: bool = False) -> dict:
        """Phase ``i`` alone at its local times ``tl`` [s] (``0 .. T_i``; at a switch
        each side's own value): ``q, v, a, jerk`` (m, n), with ``motor`` also the
        quantities of :meth:`motor`."""
        from flexitraj.common.hermite import hermite
        from flexitraj.ocp.motor_rows import MotorSide
        ps = self.phases[i]
        model, ph = ps.model, ps.phase
        tl = np.clip(np.atleast_1d(np.asarray(tl, float)), 0.0, ps.colloc.T)
        q, v, a, j = ps.colloc.sample(ps.values["q"], ps.values["v"], ps.values["a"], tl)
        out = {"q": q, "v": v, "a": a, "jerk": j}
        if not motor:
            return out
        n, mot = len(self.joint_names), np.asarray(model.index_motor, int)
        if ph.kind == "double":
            P, _ = model.evaluate("load_and_wrench", q, v, a, self._other_wrench(ps, tl))
        else:
            P, _ = model.evaluate("load_and_wrench", q, v, a)
        P = np.atleast_2d(np.asarray(P, float)).reshape(-1, n)
        xi, dxi, ddxi = (np.zeros_like(q) for _ in range(3))
        le = np.asarray(model.index_LE, int)
        xi[:, le] = q[:, le] - np.asarray(model.q_rest, float)[le]
        dxi[:, le], ddxi[:, le] = v[:, le], a[:, le]
        if self.kind == "elastic" and np.asarray(model.index_AE).size:
            ms = MotorSide(model, offset=8 if ph.kind == "double" else 2)
            _, Pp, Pd = ms.split(ps.values["e"])
            X, dX, _ = ms.deflections(ps.values["e"])
            pA = Pp[ms.ae_in_mot]
            C, B = ms.C, ms.Bxi
            tk = ps.colloc.t
            k = np.clip(np.searchsorted(tk, tl, side="right") - 1, 0, tk.size - 2)
            h = (tk[k + 1] - tk[k])[:, None]
            f = ((tl - tk[k]) / h[:, 0])[:, None]
            x_t = hermite(X[:, k].T, dX[:, k].T, X[:, k + 1].T, dX[:, k + 1].T, h, f)
            y0, d0, y1, d1 = pA[:, k].T, Pd[:, k].T, pA[:, k + 1].T, Pd[:, k + 1].T
            p_t = hermite(y0, d0, y1, d1, h, f)
            # the slope of p's Hermite interpolant
            pd_t = ((6 * f ** 2 - 6 * f) * (y0 - y1) / h
                    + (3 * f ** 2 - 4 * f + 1) * d0 + (3 * f ** 2 - 2 * f) * d1)
            ae = ms.ae
            xi[:, ae] = x_t
            dxi[:, ae] = -(p_t + C * x_t) / B
            ddxi[:, ae] = -(pd_t + C * dxi[:, ae]) / B
            P[:, ae] = p_t
        th, dth, ddth = q[:, mot] - xi[:, mot], v[:, mot] - dxi[:, mot], a[:, mot] - ddxi[:, mot]
        I_, B_, S_ = (np.asarray(x, float) for x in (model.motor_I, model.motor_B,
                                                      model.motor_S))
        out.update(xi=xi, load=P, theta=th, dtheta=dth, ddtheta=ddth,
                   u=I_ * ddth + B_ * dth + S_ * P[:, mot])
        return out

    def periodic_residual(self) -> dict:
        """A periodic gait's end relabelled against its start: ``{name: max |x(0) - S
        x(T)|}`` for ``q, v, a, xi`` (over joint_names) and ``theta, u`` (over
        motor_names), ``S`` the left <-> right relabelling (``stats["relabel"]``)."""
        S = np.asarray(self.stats["relabel"], float)
        start = self.local(0, 0.0, motor=True)
        end = self.local(len(self.phases) - 1, self.phases[-1].colloc.T, motor=True)
        mot = [self.joint_names.index(nm) for nm in self.motor_names]
        Sm = S[np.ix_(mot, mot)]
        out = {}
        for key in ("q", "v", "a", "xi", "theta", "u"):
            M = S if key in ("q", "v", "a", "xi") else Sm
            out[key] = float(np.max(np.abs(start[key][0] - M @ end[key][0])))
        return out

    def switch_jumps(self) -> dict:
        """The largest jump of each quantity of :meth:`local` (with the motor side) over
        the switches: ``{name: max |x(t_s+) - x(t_s-)|}`` (units of the quantity)."""
        out = {}
        for i in range(len(self.phases) - 1):
            end = self.local(i, self.phases[i].colloc.T, motor=True)
            start = self.local(i + 1, 0.0, motor=True)
            for key in end:
                out[key] = max(out.get(key, 0.0), float(np.max(np.abs(end[key] - start[key]))))
        return out

    def contacts(self, t) -> dict:
        """The feet and ZMP° at the instants ``t`` (world frame, the walk's start root sole
        at the origin): ``{"left" | "right": {"wrench": (m, 6), "cop": (m, 2), "at": (m, 2),
        "loaded": (m,) bool}, "zmp": (m, 2), "phase": (m,)}``. A wrench is the robot's on the
        ground at that sole (moment about the sole point); the foot in the air has zero."""
        t = np.atleast_1d(np.asarray(t, float))
        s = self.sample(t)
        m = t.size
        out = {side: {"wrench": np.zeros((m, 6)), "cop": np.full((m, 2), np.nan),
                      "at": np.full((m, 2), np.nan), "loaded": np.zeros(m, bool)}
               for side in ("left", "right")}
        zmp = np.zeros((m, 2))
        for i in np.unique(s["phase"]):
            sel = s["phase"] == i
            ps = self.phases[i]
            ph = ps.phase
            q, v, a = s["q"][sel], s["v"][sel], s["a"][sel]
            o = np.append(ph.root_at, 0.0)
            if ph.kind == "double":
                Fb = self._other_wrench(ps, np.clip(t[sel] - ph.t0, 0.0, ps.colloc.T))
                _, wa = ps.model.evaluate("load_and_wrench", q, v, a, Fb)
                # the other sole where it is (on its footstep at the knots, within the
                # transcription's error between them)
                pb = np.asarray(ps.model.point(q, ps.other_sole), float).reshape(-1, 3)
                wt = total_wrench(np.array(wa, float).reshape(-1, 6), Fb, pb)
                feet = ((ph.stance, np.array(wa, float).reshape(-1, 6), np.zeros_like(pb)),
                        (ph.other, Fb, pb))
            else:
                _, wa = ps.model.evaluate("load_and_wrench", q, v, a)
                wt = np.array(wa, float).reshape(-1, 6)
                feet = ((ph.stance, wt, np.zeros((q.shape[0], 3))),)
            zmp[sel] = zmp_from_wrench(wt) + o[:2]
            for side, w, p in feet:
                wr = np.asarray(w, float).reshape(-1, 6)
                rec = out[side]
                rec["wrench"][sel] = wr
                with np.errstate(divide="ignore", invalid="ignore"):
                    cop = zmp_from_wrench(wr)       # the foot's own wrench about its point
                # the moment is about the sole point p (root: the origin)
                rec["cop"][sel] = cop + p[:, :2] + o[:2]
                rec["at"][sel] = p[:, :2] + o[:2]
                rec["loaded"][sel] = wr[:, 2] < 0.0
        out["zmp"] = zmp
        out["phase"] = s["phase"]
        return out

    def sole_positions(self, t, side: str) -> np.ndarray:
        """World position (m, 3) of ``side``'s sole point at the instants ``t``."""
        t = np.atleast_1d(np.asarray(t, float))
        s = self.sample(t)
        out = np.zeros((t.size, 3))
        for i in np.unique(s["phase"]):
            sel = s["phase"] == i
            ps = self.phases[i]
            ph = ps.phase
            name = self.stats["soles"][side]
            p = np.atleast_2d(ps.model.point(s["q"][sel], name))
            out[sel] = p.reshape(-1, 3) + np.append(ph.root_at, 0.0)
        return out

    def stick_nodes(self) -> tuple[tuple, np.ndarray]:
        """The stick figure of the walk: ``(names, segments)``: the movable joints' frames
        and the named points (every phase's model has them), and the (k, 2) index pairs of
        the lines joining each to its nearest movable ancestor in the robot as described
        (a point on a locked link: to that link's carrier; the root chain: to the root's
        sole point)."""
        ps0 = self.phases[0]
        base = self.stats.get("tree") or {}
        joints = list(self.joint_names)
        points = list(ps0.model.point_names)
        points = [p for p in points if all(p in ps.model.point_names for ps in self.phases)]
        names = tuple(joints + points)
        parent = dict(base.get("parents", {}))
        carrier = dict(base.get("points", {}))

        def movable(j):
            while j is not None and j not in joints:
                j = parent.get(j)
            return j

        root_sole = self.stats["soles"][self.stats.get("root_side", "right")]
        seg = []
        for j in joints:
            a = movable(parent.get(j))
            seg.append((names.index(a) if a is not None else names.index(root_sole),
                        names.index(j)))
        for p in points:
            a = movable(carrier.get(p))
            if a is not None:
                seg.append((names.index(a), names.index(p)))
        return names, np.array(seg, int).reshape(-1, 2)

    @property
    def weight(self) -> float:
        """The robot's weight [N]."""
        m = self.phases[0].model
        return float(m.total_mass * np.linalg.norm(m.robot.gravity))

    def grid(self, dt: float = 1.0e-3) -> dict:
        """See :meth:`_grid`; computed once per ``dt``."""
        cache = self.__dict__.setdefault("_grids", {})
        if dt not in cache:
            cache[dt] = self._grid(dt)
        return cache[dt]

    def _grid(self, dt: float = 1.0e-3) -> dict:
        """The walk on a uniform grid of spacing ``dt`` [s], world frame, time-first:
        ``t`` (m,), ``phase`` (m,), ``q, dq, ddq, xi, load`` (m, n), ``theta, dtheta, u``
        (m, nu), ``zmp`` (m, 2), per side ``{side}_wrench`` (m, 6), ``{side}_cop``,
        ``{side}_at`` (m, 2), ``{side}_loaded`` (m,), ``{side}_sole`` (m, 3),
        ``{side}_tilt``, ``{side}_yaw`` (m,) [rad] (the sole's angle from flat, its angle
        about the vertical from the standing pose's), ``stick_p`` (m, k, 3)
        (the nodes of :meth:`stick_nodes`)."""
        T = self.duration
        m = int(round(T / dt))
        t = np.linspace(0.0, T, m + 1) if abs(m * dt - T) < 1e-9 else np.append(
            np.arange(0.0, T, dt), T)
        s = self.sample(t)
        mo = self.motor(t)
        c = self.contacts(t)
        out = {"t": t, "phase": s["phase"], "q": s["q"], "dq": s["v"], "ddq": s["a"],
               "xi": mo["xi"], "load": mo["load"], "theta": mo["theta"],
               "dtheta": mo["dtheta"], "u": mo["u"], "zmp": c["zmp"]}
        names, _ = self.stick_nodes()
        nodes = np.zeros((t.size, len(names), 3))
        for side in ("left", "right"):
            for key in ("wrench", "cop", "at", "loaded"):
                out[f"{side}_{key}"] = c[side][key]
            out[f"{side}_sole"] = np.zeros((t.size, 3))
            out[f"{side}_tilt"] = np.zeros(t.size)
            out[f"{side}_yaw"] = np.zeros(t.size)
        nj = len(self.joint_names)
        for i in np.unique(s["phase"]):
            sel = s["phase"] == i
            ps = self.phases[i]
            model, o = ps.model, np.append(ps.phase.root_at, 0.0)
            q = s["q"][sel]
            P = np.asarray(model.evaluate("points", q), float).reshape(q.shape[0], 3, -1)
            F = model.evaluate("frames", q)
            for k, nm in enumerate(names):
                if k < nj:
                    kj = model.frame_names.index(nm)
                    nodes[sel, k] = np.asarray(F[2 * kj + 1], float).reshape(-1, 3) + o
                else:
                    nodes[sel, k] = P[:, :, model.point_names.index(nm)] + o
            q0 = np.zeros(model.n)
            F0 = model.evaluate("frames", q0)
            for side in ("left", "right"):
                sole = self.stats["soles"][side]
                out[f"{side}_sole"][sel] = P[:, :, model.point_names.index(sole)] + o
                carrier_ = model.robot.point(sole).joint
                if carrier_ not in model.frame_names:      # on the root (ground) link
                    continue
                kj = model.frame_names.index(carrier_)
                R = np.asarray(F[2 * kj], float).reshape(-1, 3, 3)
                R0 = np.asarray(F0[2 * kj], float).reshape(3, 3)
                Rr = R @ R0.T
                out[f"{side}_tilt"][sel] = np.arccos(np.clip(Rr[:, 2, 2], -1.0, 1.0))
                out[f"{side}_yaw"][sel] = np.arctan2(Rr[:, 1, 0], Rr[:, 0, 0])
        out["stick_p"] = nodes
        return out

    def summary(self) -> str:
        lines = [f"{self.kind} walk reference: {self.status}, {len(self.phases)} phases, "
                 f"{self.duration:.3f} s"]
        for ps in self.phases:
            ph = ps.phase
            lines.append(f"  {ph.kind:6s} support on the {ph.stance:5s} sole "
                         f"{ph.t0:6.3f} - {ph.t1:6.3f} s ({ps.colloc.N} intervals)")
        return "\n".join(lines)
