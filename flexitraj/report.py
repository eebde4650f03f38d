"""Plain-text reports of generated models (what ``flexitraj model`` prints)."""
from __future__ import annotations

from .dynamics import ElasticModel


def structure_text(model: ElasticModel) -> str:
    """Human-readable structure of a generated elastic model.

    Lists the joints of each type, the counts ne/eo/nr/nc of the seed, the layout
    of the state ``x`` and the input ``u``, and the equation blocks (14)–(17).
    """
    s = model.structure
    by_type = {t: [nm for nm, ty in zip(s.joint_names, s.types) if ty == t] for t in ("AE", "LE", "AR")}
    by_type["LR"] = list(s.locked)
    lines = [f"robot {model.robot.name}: {len(model.robot.joints)} joints, "
             f"mass {model.total_mass:.3f} kg",
             f"  AE (active, elastic)  eo = {s.eo:2d}: {', '.join(by_type['AE']) or '-'}",
             f"  LE (locked, elastic)  ne = {s.ne:2d}: {', '.join(by_type['LE']) or '-'}",
             f"  AR (active, rigid)    nr = {s.nr:2d}: {', '.join(by_type['AR']) or '-'}",
             f"  LR (locked, rigid)    nc = {s.nc:2d}: {', '.join(by_type['LR']) or '-'}",
             "",
             f"state x = (q, dq, theta, dtheta): nx = 2*{s.n} + 2*{s.eo} = {s.nx}"]
    n, e = s.n, s.eo
    lines.append(f"  x[0:{n}]        q       {', '.join(s.joint_names)}")
    lines.append(f"  x[{n}:{2 * n}]      dq      (same order)")
    if e:
        lines.append(f"  x[{2 * n}:{2 * n + e}]      theta   {', '.join(model.elastic_motor_names)}")
        lines.append(f"  x[{2 * n + e}:{2 * n + 2 * e}]      dtheta  (same order)")
    lines.append(f"input u (volts): nu = {s.nu}: {', '.join(s.motor_names) or '-'}")
    lines += ["",
              "equation blocks (P = H ddq + h + J^T F, the load torque):",
              f"  (14) LE  0 = P + C xi + Bxi dxi                      {s.ne:2d} rows",
              f"  (15) AE  0 = P + C xi + Bxi dxi                      {s.eo:2d} rows",
              f"  (16) AE  u = I ddtheta + B dtheta - S (C xi + Bxi dxi) {s.eo:2d} rows",
              f"  (17) AR  u = I ddq + B dq + S P                      {s.nr:2d} rows",
              f"  LR joints are constants of the kinematics         {s.nc:2d} removed",
              "",
              f"build time {model.build_time:.3f} s"]
    return "\n".join(lines)
