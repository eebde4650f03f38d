"""The reference of a walk: its phases, each on its own grid and over its own model.

A :class:`WalkReference` holds, per phase (:class:`~flexitraj.ocp.tasks.walk.Phase`), the
solved link motion ``q°, v°, a°`` at the phase's collocation points (a C³ spline: Hermite–
Simpson with a continuous jerk, continuous through every switch), the extra variables (ZMP°,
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
        n = len(self.joint_names)
        out = {key: np.zeros((t.size, n)) for key in ("q", "v", "a", "jerk")}
        for i in np.unique(k):
            sel = k == i
            ps = self.phases[i]
            tl = np.clip(t[sel] - ps.phase.t0, 0.0, ps.colloc.T)
            q, v, a, j = ps.colloc.sample(ps.values["q"], ps.values["v"], ps.values["a"], tl)
            out["q"][sel], out["v"][sel], out["a"][sel], out["jerk"][sel] = q, v, a, j
        out["phase"] = k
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
                tl = np.clip(t[sel] - ph.t0, 0.0, ps.colloc.T)
                Fb = np.stack([np.interp(tl, ps.colloc.t, ps.values["e"][2 + r])
                               for r in range(6)], axis=1)
                _, wa = ps.model.evaluate("load_and_wrench", q, v, a, Fb)
                pb = np.append(ph.other_to - ph.root_at, 0.0)
                wt = total_wrench(np.array(wa, float).reshape(-1, 6), Fb, pb)
                feet = ((ph.stance, np.array(wa, float).reshape(-1, 6), np.zeros(3)),
                        (ph.other, Fb, pb))
            else:
                _, wa = ps.model.evaluate("load_and_wrench", q, v, a)
                wt = np.array(wa, float).reshape(-1, 6)
                feet = ((ph.stance, wt, np.zeros(3)),)
            zmp[sel] = zmp_from_wrench(wt) + o[:2]
            for side, w, p in feet:
                wr = np.asarray(w, float).reshape(-1, 6)
                rec = out[side]
                rec["wrench"][sel] = wr
                with np.errstate(divide="ignore", invalid="ignore"):
                    cop = np.stack([-wr[:, 4] / wr[:, 2], wr[:, 3] / wr[:, 2]], axis=1)
                # the moment is about the sole point p (root: the origin)
                rec["cop"][sel] = cop + p[:2] + o[:2]
                rec["at"][sel] = p[:2] + o[:2]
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

    def summary(self) -> str:
        lines = [f"{self.kind} walk reference: {self.status}, {len(self.phases)} phases, "
                 f"{self.duration:.3f} s"]
        for ps in self.phases:
            ph = ps.phase
            lines.append(f"  {ph.kind:6s} support on the {ph.stance:5s} sole "
                         f"{ph.t0:6.3f} - {ph.t1:6.3f} s ({ps.colloc.N} intervals)")
        return "\n".join(lines)
