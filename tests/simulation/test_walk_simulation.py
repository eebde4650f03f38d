"""A walk in closed loop on flexitraj's own plant (flexitraj.simulation.walking), checked
against independent references:

* the double support's plant (model.closed_chain) against the constrained dynamics
  written from the inertia matrix (CRBA) and finite-difference Jacobians of the held rows:
  ``[H J^T; J 0] [ddq; mu] = [tau - h; -dJ dq - 2 omega J dq]``;
* the inelastic impact against its definition (the held rows' velocity zero, the
  velocity change of least kinetic energy: Gauss's principle);
* the compiled RK4 closed loop against scipy's Radau (tight tolerances, restarted at every
  control sample with the held input), across a touch-down and across a lift-off where
  the robot is re-rooted at its other sole;
* the feet's wrenches against the momentum rates of the link masses, and the closure,
  along a whole walk under every law;
* single support welded in MuJoCo against flexitraj's plant (the half step's check).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexitraj.analysis.walk import walk_tracking_metrics
from flexitraj.model.cache import cached_model
from flexitraj.model.closed_chain import ROWS, ClosedChainModel, held_values
from flexitraj.model.dynamics import armature
from flexitraj.ocp.walking import Stances
from flexitraj.simulation.walking import simulate_walk


@pytest.fixture(scope="module")
def walk(walk13_two_steps):
    return walk13_two_steps


@pytest.fixture(scope="module")
def pd_run(walk):
    problem, refs = walk
    return simulate_walk(problem, refs["elastic"])


def _closed(problem, rows=ROWS[:5], seed=0):
    st = Stances(problem.robot, problem.task)
    base = cached_model(st.robots[st.root], force_point="l_sole")
    rng = np.random.default_rng(seed)
    q = 0.05 * rng.standard_normal(base.n)
    model = ClosedChainModel(base, sole="l_sole", rows=rows,
                             target=held_values(base, q, "l_sole") + 1e-3)
    x = np.r_[q, 0.3 * rng.standard_normal(base.n), q[base.index_AE] - 0.01,
              0.1 * rng.standard_normal(base.n_theta)]
    return base, model, x, rng.standard_normal(base.nu)


def _held_jacobian_fd(base, q, rows, eps=1e-6):
    idx = [ROWS.index(r) for r in rows]
    return np.stack([(held_values(base, q + eps * e, "l_sole")[idx]
                      - held_values(base, q - eps * e, "l_sole")[idx]) / (2 * eps)
                     for e in np.eye(base.n)], axis=1)


def test_closed_chain_dynamics_against_the_constrained_equations(walk):
    problem, _ = walk
    base, model, x, u = _closed(problem)
    n = base.n
    q, dq = x[:n], x[n:2 * n]
    H = base.mass_matrix(q) + np.diag(armature(base))
    free = base.state_derivative(x, u, np.zeros(6))            # no contact
    J = _held_jacobian_fd(base, q, model.rows)
    h = 1e-5
    dJdq = (_held_jacobian_fd(base, q + h * dq, model.rows)
            - _held_jacobian_fd(base, q - h * dq, model.rows)) / (2 * h) @ dq
    g = model.residual(q)
    w = model.omega
    k = J.shape[0]
    K = np.block([[H, J.T], [J, np.zeros((k, k))]])
    rhs = np.r_[H @ free[n:2 * n], -dJdq - 2 * w * (J @ dq) - w ** 2 * g]
    ddq = np.linalg.solve(K, rhs)[:n]
    dx = model.state_derivative(x, u)
    assert np.max(np.abs(dx[n:2 * n] - ddq)) < 1e-5 * np.max(np.abs(ddq))
    # the rest of the state derivative is the free robot's (the motors behind springs)
    np.testing.assert_allclose(np.r_[dx[:n], dx[2 * n:]], np.r_[free[:n], free[2 * n:]],
                               rtol=0, atol=1e-9)
    # the wrench: its generalized force is J^T mu (the robot's ground wrench is F)
    F = model.closure_wrench(x, u)
    J6 = base.jacobian(q, "l_sole")
    gen = -J6.T @ F
    mu = np.linalg.lstsq(J.T, gen, rcond=None)[0]
    np.testing.assert_allclose(J.T @ mu, gen, atol=1e-8 * np.max(np.abs(gen)))


def test_impact_holds_the_sole_with_the_least_kinetic_energy(walk):
    problem, _ = walk
    base, model, x, _ = _closed(problem, seed=1)
    n = base.n
    xp = model.impact(x)
    q, dq, dqp = x[:n], x[n:2 * n], xp[n:2 * n]
    J = _held_jacobian_fd(base, q, model.rows)
    assert np.max(np.abs(J @ dqp)) < 1e-6 * np.max(np.abs(J @ dq))
    H = base.mass_matrix(q) + np.diag(armature(base))
    # Gauss: of the velocities that hold the rows (dqp + a null-space direction), dqp
    # is the nearest to dq in the kinetic-energy metric
    N = np.linalg.svd(J)[2][J.shape[0]:].T
    rng = np.random.default_rng(2)
    e0 = (dqp - dq) @ H @ (dqp - dq)
    for _ in range(5):
        v = dqp + N @ (1e-2 * rng.standard_normal(N.shape[1]))
        assert (v - dq) @ H @ (v - dq) > e0
    np.testing.assert_array_equal(xp[2 * n:], x[2 * n:])     # the rotors keep theirs


def _put_down_and_impact(base, x, rows, sole):
    """The touch-down written independently: the posture projected onto the floor (sole
    flat at height 0, its x, y, yaw kept) by Newton steps in the kinetic-energy metric,
    then ``[H J^T; J 0] [dq+; p] = [H dq; 0]`` (finite-difference Jacobians)."""
    n = base.n
    x = np.array(x, float)
    idx = [ROWS.index(r) for r in rows]
    target = held_values(base, x[:n], sole)
    target[[2, 3, 4]] = 0.0
    H = lambda q: base.mass_matrix(q) + np.diag(armature(base))     # noqa: E731
    for _ in range(10):
        q = x[:n]
        g = held_values(base, q, sole)[idx] - target[idx]
        J = _held_jacobian_fd(base, q, rows)
        HiJ = np.linalg.solve(H(q), J.T)
        x[:n] = q - HiJ @ np.linalg.solve(J @ HiJ, g)
    q, dq = x[:n], x[n:2 * n]
    J = _held_jacobian_fd(base, q, rows)
    k = J.shape[0]
    K = np.block([[H(q), J.T], [J, np.zeros((k, k))]])
    x[n:2 * n] = np.linalg.solve(K, np.r_[H(q) @ dq, np.zeros(k)])[:n]
    return x, target


@pytest.mark.parametrize("window", [(1.28, 1.33), (1.43, 1.48)],
                         ids=["touch-down", "lift-off-and-reroot"])
def test_walk_simulator_against_radau_across_a_switch(walk, pd_run, window):
    """From the run's state at ``window[0]``, Radau (rtol 1e-10) with the run's held
    inputs, one control period at a time from the run's state, through the switch: at a
    touch-down the sole put down and the impact written independently (Newton in the
    kinetic-energy metric, the impact's KKT system) against the run's state after them;
    at a lift-off the robot re-rooted at its other sole. Link angles and speeds agree to
    RK4's accuracy."""
    problem, refs = walk
    sim = pd_run
    st = Stances(problem.robot, problem.task)
    dt = sim.dt
    k0, k1 = int(round(window[0] / dt)), int(round(window[1] / dt))
    table = refs["elastic"].phase_table()
    soles = {"left": problem.task.walk.left_sole, "right": problem.task.walk.right_sole}
    base0 = cached_model(st.robots[st.root])
    ae = base0.motor_is_AE
    n = base0.n

    def state(k):
        return np.r_[sim.q[k], sim.dq[k], sim.theta[k][ae], sim.dtheta[k][ae]]

    worst_q, worst_v, impacts = 0.0, 0.0, 0
    model = None
    for k in range(k0, k1):
        i = int(sim.phase[k])
        ph = table[i]
        other = "left" if ph["stance"] == "right" else "right"
        x = state(k)
        if ph["kind"] == "single":
            model = cached_model(st.robots[ph["stance"]])
        elif model is None or not isinstance(model, ClosedChainModel):
            base = cached_model(st.robots[ph["stance"]], force_point=soles[other])
            rows = tuple(sim.phases[i]["rows"])
            target = held_values(base, sim.q[int(round(ph["t0"] / dt))], soles[other])
            model = ClosedChainModel(base, sole=soles[other], rows=rows, target=target)
        # the period ending at a touch-down: on the swing's model, then the touch-down
        nxt = int(sim.phase[k + 1])
        lands = table[nxt]["kind"] == "double" and ph["kind"] == "single"
        u = sim.u[k]
        sol = solve_ivp(lambda _t, y: np.asarray(model.state_derivative(y, u), float).ravel(),
                        (0.0, dt), x, method="Radau", rtol=1e-10, atol=1e-12)
        y = sol.y[:, -1]
        if lands:
            nph = table[nxt]
            base = cached_model(st.robots[nph["stance"]], force_point=soles[other])
            y, target = _put_down_and_impact(base, y, tuple(sim.phases[nxt]["rows"]),
                                             soles[other])
            model = ClosedChainModel(base, sole=soles[other],
                                     rows=tuple(sim.phases[nxt]["rows"]), target=target)
            impacts += 1
        run = state(k + 1)
        worst_q = max(worst_q, float(np.max(np.abs(y[:n] - run[:n]))))
        worst_v = max(worst_v, float(np.max(np.abs(y[n:2 * n] - run[n:2 * n]))))
    assert impacts == (1 if window[0] < 1.3 else 0)
    assert worst_q < 1e-7 and worst_v < 1e-4


def test_walk_runs_every_phase_under_every_law(walk, pd_run):
    """The elastic walk (two steps, 8 intervals per single support) tracked under every
    law: every phase runs, the soles are held, the two feet's wrenches add up to the
    wrench of the link masses' motion and the tracking stays within what the coarse
    reference allows."""
    problem, refs = walk
    ref = refs["elastic"]
    runs = {"pd": pd_run}
    for law in ("pd+torque", "tvlqr", "pd+zmp"):
        runs[law] = simulate_walk(replace(problem, control=replace(problem.control, law=law)),
                                  ref)
    for law, sim in runs.items():
        assert sim.success, (law, sim.message)
        assert [p["kind"] for p in sim.phases] == ["double", "single"] * 2 + ["double"]
        m = walk_tracking_metrics(sim, foot=problem.robot.foot, root=ref.stats["root_side"],
                                  weight=ref.weight)
        assert m["closure_residual_max"] < 1e-6, law
        assert m["link_error_max"] < 0.05, law
        # both feet's wrenches add up to the wrench of the link masses' motion (momentum
        # rates of every body, no recursion, no contact model), its accelerations the
        # plant's at the run's states, away from the switch instants
        st = Stances(problem.robot, problem.task)
        soles = {"left": problem.task.walk.left_sole, "right": problem.task.walk.right_sole}
        table = ref.phase_table()
        for i, ph in enumerate(table):
            rows = np.flatnonzero(sim.phase == i)[2:-2:25]
            other = "left" if ph["stance"] == "right" else "right"
            if ph["kind"] == "single":
                m = cached_model(st.robots[ph["stance"]])
            else:
                base = cached_model(st.robots[ph["stance"]], force_point=soles[other])
                k0 = int(np.flatnonzero(sim.phase == i)[0])
                tgt = held_values(base, sim.q[k0], soles[other])
                tgt[[2, 3, 4]] = 0.0
                m = ClosedChainModel(base, sole=soles[other], rows=tuple(sim.phases[i]["rows"]),
                                     target=tgt)
            # the root's place in the world as the run put it (the first sole at the
            # origin; where the robot was re-rooted, its held sole's place and yaw)
            o, psi = np.zeros(3), 0.0
            for ev in sim.events:
                if ev["event"] == "lift-off" and "new_root" in ev and ev["t"] <= ph["t0"] + 1e-9:
                    o, psi = np.append(ev["root_at"], 0.0), ev["root_yaw"]
            c, sn = np.cos(psi), np.sin(psi)
            Rt = np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]])   # world -> root
            ae = m.motor_is_AE
            for k in rows:
                x = np.r_[sim.q[k], sim.dq[k], sim.theta[k][ae], sim.dtheta[k][ae]]
                ddq = np.asarray(m.state_derivative(x, sim.u[k]), float)[m.n:2 * m.n]
                wm = np.asarray(m.evaluate("wrench_masses", sim.q[k], sim.dq[k], ddq), float)
                total = np.zeros(6)
                for side in ("left", "right"):
                    f = np.asarray(sim.feet[side]["wrench"])[k]
                    f = np.r_[Rt @ f[:3], Rt @ f[3:]]
                    p = Rt @ (np.asarray(sim.feet[side]["sole"])[k] - o)
                    total[:3] += f[:3]
                    total[3:] += f[3:] + np.cross(p, f[:3])
                np.testing.assert_allclose(total, wm, atol=1e-6 * np.abs(wm).max(),
                                           err_msg=f"{law} phase {i} t = {sim.t[k]:.3f}")
    # one lift-off re-roots the robot at the sole it stepped on, near its planned place
    lift = [ev for ev in pd_run.events if ev["event"] == "lift-off" and "new_root" in ev]
    assert len(lift) == 1
    planned = [p["root_at"] for p in ref.phase_table() if p["stance"] == lift[0]["new_root"]]
    assert np.linalg.norm(np.subtract(lift[0]["root_at"], planned[0])) < 2e-3


def test_single_support_welded_in_mujoco_agrees_with_flexitraj(walk):
    """A walk's single support on the root sole, from the reference's state: MuJoCo's
    welded plant and flexitraj's agree as on the half step."""
    pytest.importorskip("mujoco")
    import flexitraj as ft
    from flexitraj.simulation.walking import phase_reference
    problem, refs = walk
    ref = refs["elastic"]
    i = next(k for k, p in enumerate(ref.phase_table())
             if p["kind"] == "single" and p["stance"] == ref.stats["root_side"])
    prob, pref = phase_reference(problem, ref, i)
    own = ft.simulate(prob, pref, initial_state="reference", duration=0.2)
    mj = ft.simulate(prob, pref, initial_state="reference", duration=0.2, plant="mujoco")
    assert own.success and mj.success
    assert np.max(np.abs(own.q - mj.q)) < 1e-6


def test_soles_held_in_mujoco_agree_with_flexitraj_along_the_walk(walk, pd_run):
    """The whole walk with the soles held phase by phase: MuJoCo's welds (soft
    constraints, time constant 4 steps) against flexitraj's held soles, within 1e-4 rad
    before the first touch-down. On this coarse reference the gap is the yaw of the second
    sole, which a weld holds and flexitraj's closed chain of the 13-DOF humanoid leaves
    free (its hips z are locked): it does not shrink with MuJoCo's step (on 24 intervals,
    where that yaw is smaller, 3.2e-5 rad at 8 steps per period, 8.3e-6 at 16)."""
    pytest.importorskip("mujoco")
    from flexitraj.simulation.mujoco_walk import simulate_walk_mujoco
    problem, refs = walk
    gaps = []
    for ns in (8, 16):
        sim = simulate_walk_mujoco(problem, refs["elastic"], floor=False, substeps=ns)
        assert sim.success and sim.plant == "mujoco"
        first = (sim.phase == 0) | (sim.phase == 1)         # before the first touch-down
        gaps.append(float(np.max(np.abs(sim.q[first] - pd_run.q[first]))))
    assert gaps[0] < 1e-4 and gaps[1] < 1.1 * gaps[0]


@pytest.fixture(scope="module")
def four_steps():
    """walk13's four steps (8 intervals per single support): the elastic walk."""
    import flexitraj as ft
    from paths import PROBLEMS
    from flexitraj.ocp.walking import synthesize_walk
    problem = ft.load_problem(PROBLEMS / "walk13.toml", overrides=["transcription.intervals=8"])
    return problem, synthesize_walk(problem, reference="elastic")


def test_elastic_walk_walks_four_steps_on_the_mujoco_floor(four_steps):
    """The free robot on the MuJoCo floor tracks walk13's elastic reference under pd (the
    law the README recommends) through its four steps without falling; each foot lands
    and lifts near the plan's instants and barely slips."""
    pytest.importorskip("mujoco")
    import flexitraj as ft
    problem, ref = four_steps
    sim = ft.simulate(problem, ref, plant="mujoco-floor")
    assert sim.success and not sim.extra["fell"], sim.message
    assert sim.t[-1] == pytest.approx(ref.duration)
    ev = [e for side in ("left", "right") for e in sim.extra["contacts"][side]]
    assert len(ev) == 8                        # four touch-downs, four lift-offs
    assert all(e["t_run"] is not None and abs(e["t_run"] - e["t_plan"]) < 0.08 for e in ev)
    assert max(sim.extra["slip_max"].values()) < 0.01
    assert sim.extra["trunk_error"] < 0.05
