"""Plain-text reports of generated models (what ``flexitraj model`` prints)."""
from __future__ import annotations

from flexitraj.model.dynamics import ElasticModel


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


def structure_markdown(model: ElasticModel, *, latex: bool = False) -> str:
    """The equations of the generated model for its configuration (Markdown, or
    LaTeX when ``latex``), with the joints of each block (seed eqs. 14–17)."""
    s = model.structure
    rows = {t: [nm for nm, ty in zip(s.joint_names, s.types) if ty == t] for t in ("LE", "AE", "AR")}

    def names(t):
        return ", ".join(rows[t]) if rows[t] else "(none)"

    if latex:
        lines = [r"\begin{align}",
                 r"P &= H(q)\,\ddot q + h(q,\dot q) + J^T F \\",
                 rf"0_{{{s.ne}}} &= P_n + C_n \xi_n + B_{{\xi n}} \dot\xi_n && \text{{(14) LE: {names('LE')}}} \\",
                 rf"0_{{{s.eo}}} &= P_e + C_e \xi_e + B_{{\xi e}} \dot\xi_e && \text{{(15) AE: {names('AE')}}} \\",
                 rf"u_e &= I_e \ddot\theta_e + B_e \dot\theta_e - S_e (C_e \xi_e + B_{{\xi e}} \dot\xi_e) && \text{{(16) AE motors}} \\",
                 rf"u_k &= I_k \ddot q_k + B_k \dot q_k + S_k P_k && \text{{(17) AR: {names('AR')}}}",
                 r"\end{align}",
                 rf"% LR (constants of the kinematics): {', '.join(s.locked) or '(none)'}"]
        return "\n".join(lines)
    lines = [f"# Model of `{model.robot.name}`", "",
             f"{s.n} link coordinates q, {s.eo} motor angles theta, {s.nu} inputs u (volts); "
             f"state size {s.nx}.", "",
             "| block | equation | rows | joints |", "|---|---|---|---|",
             "| load | P = H(q) ddq + h(q, dq) + J^T F | "
             f"{s.n} | {', '.join(s.joint_names)} |",
             f"| (14) LE | 0 = P + C xi + Bxi dxi, xi = q - q_rest | {s.ne} | {names('LE')} |",
             f"| (15) AE | 0 = P + C xi + Bxi dxi, xi = q - theta | {s.eo} | {names('AE')} |",
             f"| (16) AE | u = I ddtheta + B dtheta - S (C xi + Bxi dxi) | {s.eo} | {names('AE')} |",
             f"| (17) AR | u = I ddq + B dq + S P | {s.nr} | {names('AR')} |",
             f"| LR | q = q_locked (constant) | {s.nc} | {', '.join(s.locked) or '(none)'} |"]
    return "\n".join(lines)
