"""What an identification returns: :class:`IdentificationResult` (a result object with
a status, after :class:`scipy.optimize.OptimizeResult`) of one :class:`JointEstimate`
per elastic joint, and the TOML snippet of the identified values."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexitraj.errors import ProblemError

#: the methods of :func:`flexitraj.identification.identify`
METHODS = ("ls-joint", "ls-motor", "output-error")

#: a joint whose stiffness estimate has a relative standard deviation above this, or
#: whose damping estimate has one above :data:`MAX_DAMPING_RELATIVE_STD`, is reported
#: as not identified (``JointEstimate.identified`` False)
MAX_RELATIVE_STD = 0.02
MAX_DAMPING_RELATIVE_STD = 0.25


@dataclass(frozen=True)
class JointEstimate:
    """The identified spring of one elastic joint.

    Attributes
    ----------
    joint : str
    type : {"AE", "LE"}
    equation : {"joint", "motor", "output-error"}
        What it was identified from: the joint (spring) equation with the load from the
        link encoders, the motor equation, or the simulated motion.
    stiffness, damping : float [N m/rad, N m s/rad]
        ``C`` and ``Bxi``.
    stiffness_std, damping_std : float
        Their standard deviations (same units).
    nominal_stiffness, nominal_damping : float
        The problem's values, for comparison.
    residual_rms : float
        RMS of the fit residual [N m] (output error: [rad]).
    fit_ratio : float
        ``1 - |residual|² / |measured - mean|²`` of the fitted quantity (1: perfect).
    rows : int
    identified : bool
        The estimates are positive and their relative standard deviations at most
        :data:`MAX_RELATIVE_STD` (C) and :data:`MAX_DAMPING_RELATIVE_STD` (Bxi).
    """

    joint: str
    type: str
    equation: str
    stiffness: float
    damping: float
    stiffness_std: float
    damping_std: float
    nominal_stiffness: float
    nominal_damping: float
    residual_rms: float
    fit_ratio: float
    rows: int
    identified: bool


def well_determined(C: float, C_std: float, B: float, B_std: float) -> bool:
    """Whether estimates ``C, Bxi`` with these standard deviations count as identified."""
    return bool(C > 0 and B > 0 and C_std <= MAX_RELATIVE_STD * C
                and B_std <= MAX_DAMPING_RELATIVE_STD * B)


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """Result of :func:`flexitraj.identification.identify`.

    Attributes
    ----------
    method : str
        One of :data:`METHODS`.
    status : {"ok", "partial", "failed"}
        "partial": some joints were not identified (see ``JointEstimate.identified``);
        "failed": the output-error iterations did not converge.
    success : bool
        ``status == "ok"``.
    message : str
    joints : tuple of JointEstimate
        One per elastic joint (AE, LE), in ``joint_names`` order.
    mass_scale, mass_scale_std : float
        The link masses' and inertias' common factor (1 and 0 unless fitted).
    fits : dict
        Per joint, ``(t (r,), measured (r,), predicted (r,))`` of the fitted quantity
        (least squares: the spring torque [N m]; output error: the link angle [rad]).
    cutoff : float [Hz]
    shifted : bool
        Whether the ZOH half-sample shift was applied.
    iterations : int
        Gauss–Newton iterations (0 for least squares).
    wall_time : float [s]
    info : dict
    """

    method: str
    status: str
    message: str
    joints: tuple
    mass_scale: float = 1.0
    mass_scale_std: float = 0.0
    fits: dict = field(default_factory=dict, repr=False)
    cutoff: float = float("nan")
    shifted: bool = True
    iterations: int = 0
    wall_time: float = 0.0
    info: dict = field(default_factory=dict, repr=False)

    @property
    def success(self) -> bool:
        return self.status == "ok"

    @property
    def stiffness(self) -> dict:
        """``{joint: C}`` [N m/rad] of the identified joints."""
        return {j.joint: j.stiffness for j in self.joints if j.identified}

    @property
    def damping(self) -> dict:
        """``{joint: Bxi}`` [N m s/rad] of the identified joints."""
        return {j.joint: j.damping for j in self.joints if j.identified}

    def estimate(self, joint: str) -> JointEstimate:
        for j in self.joints:
            if j.joint == joint:
                return j
        raise KeyError(joint)

    def overrides(self) -> list[str]:
        """The identified values as ``--set`` overrides (``joints.NAME.stiffness=C``)."""
        out = []
        for j in self.joints:
            if j.identified:
                out += [f"joints.{j.joint}.stiffness={j.stiffness:.6g}",
                        f"joints.{j.joint}.damping={max(j.damping, 0.0):.6g}"]
        return out

    def values(self) -> dict:
        """``{"joints.NAME.stiffness": C, "joints.NAME.damping": Bxi}`` [N m/rad,
        N m s/rad] of the identified joints, at full precision (a negative damping
        estimate as 0)."""
        out = {}
        for j in self.joints:
            if j.identified:
                out[f"joints.{j.joint}.stiffness"] = float(j.stiffness)
                out[f"joints.{j.joint}.damping"] = max(float(j.damping), 0.0)
        return out

    def write_problem(self, path, *, problem, source: str = ""):
        """Write the problem file ``path``: ``problem``'s file (with its own overrides)
        with the identified stiffness and damping in its joints (the joints not
        identified keep the file's values), atomically, checked by loading it.

        Parameters
        ----------
        path : str or Path
            The problem file to write; its relative paths (a robot file, a URDF) are
            re-rooted at its folder.
        problem : Problem
            A problem loaded from a file (``ft.load_problem``).
        source : str
            Where the data came from, for the header comment.

        Returns
        -------
        Path

        Raises
        ------
        ProblemError
            ``problem`` has no file, no joint was identified, or ``path`` cannot be
            written (naming it); nothing is written then.
        """
        from flexitraj.description.write import write_problem
        values = self.values()
        if not values:
            raise ProblemError("no elastic joint was identified: no problem file to write",
                               file=str(path), field="joints")
        names = ", ".join(j.joint for j in self.joints if j.identified)
        missing = ", ".join(j.joint for j in self.joints if not j.identified)
        header = (f"{problem.name} with the springs identified by flexitraj ({self.method}"
                  f"{', ' + source if source else ''}): {names}"
                  + (f"\nnot identified (the file's values kept): {missing}" if missing else "")
                  + "\nwritten from the parsed tables of " + Path(problem.file).name
                  + " (its comments are not kept)")
        return write_problem(path, source=problem, overrides=values, header=header)

    def robot(self, robot):
        """``robot`` with the identified stiffness and damping (the other joints as they
        are), e.g. the model of an elastic reference (``ft.build_model``)."""
        return robot.with_springs({j.joint: (j.stiffness, max(j.damping, 0.0))
                                   for j in self.joints if j.identified})

    def toml(self, *, source: str = "") -> str:
        """The identified values as a ``[joints]`` table of a problem file: dotted keys,
        one line per value, the standard deviation and the method in a comment."""
        lines = [f"# identified by flexitraj ({self.method}{', ' + source if source else ''})",
                 "[joints]"]
        for j in self.joints:
            if not j.identified:
                lines.append(f"# {j.joint}: not identified (C = {j.stiffness:.4g} "
                             f"± {j.stiffness_std:.2g})")
                continue
            lines.append(f"{j.joint}.stiffness = {j.stiffness:.6g}   # ± {j.stiffness_std:.2g} N m/rad")
            lines.append(f"{j.joint}.damping = {max(j.damping, 0.0):.6g}   # ± {j.damping_std:.2g} N m s/rad")
        if self.mass_scale != 1.0:
            lines.append(f"# link mass scale: {self.mass_scale:.5g} ± {self.mass_scale_std:.2g}")
        return "\n".join(lines) + "\n"

    def table(self) -> str:
        """A Markdown table of the estimates against the problem's values."""
        rows = ["| joint | type | from | C [N m/rad] | ± | vs problem | Bxi [N m s/rad] | ± | vs problem | fit |",
                "|---|---|---|---:|---:|---:|---:|---:|---:|---:|"]
        for j in self.joints:
            dc = (j.stiffness / j.nominal_stiffness - 1) if j.nominal_stiffness else np.nan
            db = (j.damping / j.nominal_damping - 1) if j.nominal_damping else np.nan
            mark = "" if j.identified else " (not identified)"
            rows.append(f"| {j.joint}{mark} | {j.type} | {j.equation} | {j.stiffness:.6g} | "
                        f"{j.stiffness_std:.2g} | {dc:+.2%} | {j.damping:.4g} | "
                        f"{j.damping_std:.2g} | {db:+.2%} | {j.fit_ratio:.4f} |")
        return "\n".join(rows)

    def __repr__(self) -> str:
        return (f"IdentificationResult({self.method}, {self.status}, {len(self.joints)} joints, "
                f"{sum(j.identified for j in self.joints)} identified)")
