"""The true robot in MuJoCo (flexitraj.export.mjcf, flexitraj.simulation.mujoco_loop).

MuJoCo is an independent engine: its equations of motion are compared with flexitraj's
(seed eqs. 14–17) at random states, its closed loop with flexitraj's simulator, and its
ZMP is computed from its own constraint forces (``cfrc_int``), not from flexitraj.
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import flexitraj as ft                          # noqa: E402
from flexitraj.export.mjcf import to_mjcf  # noqa: E402
from flexitraj.simulation.mujoco_loop import SETTLE_SPEED  # noqa: E402
from flexitraj.simulation.mujoco_plant import MujocoPlant

from paths import PROBLEMS, ROOT


def _mj_derivative(plant, x, u):
    """(ddq, ddtheta_AE) of MuJoCo's forward dynamics at flexitraj's state x, input u."""
    plant.set_state(x)
    plant.d.ctrl[plant.act] = u
    mujoco.mj_forward(plant.m, plant.d)
    qacc = plant.d.qacc
    ddq = np.array([sum(qacc[a] for a in va) for va in plant.q_vel])
    return np.r_[ddq, qacc[plant.th_vel]]


@pytest.mark.parametrize("name", ["halfstep13", "halfstep13_soft", "arm2", "toytree",
                                  "talos_halfstep", "slidetree", "halfstep13_elastic_floor"])
def test_mjcf_equations_are_the_models(name):
    """MuJoCo's forward dynamics of the MJCF equal flexitraj's eqs. 14–17 (AE rotor +
    spring hinges, AR armature, LE springs) at random states and voltages; on a tree with
    prismatic joints (slides), and with the robot on an elastic deck (the deck's slide and
    hinges with their springs, its dynamics coupled with the robot's)."""
    if name == "slidetree":
        import dataclasses
        import pinocchio_ref
        problem = ft.load_problem(PROBLEMS / "toytree.toml")
        robot = pinocchio_ref.load("slidetree")
        problem = dataclasses.replace(problem, robot=robot, control=dataclasses.replace(
            problem.control, kp=np.ones(len(robot.motor_names)),
            kv=np.ones(len(robot.motor_names))))
    else:
        problem = ft.load_problem(PROBLEMS / f"{name}.toml")
    model = ft.build_model(problem.robot)
    plant = MujocoPlant(problem, model, floor=False, timestep=1e-4)
    rng = np.random.default_rng(1)
    n, e = model.n, model.n_theta
    for _ in range(5):
        q, dq = 0.4 * rng.standard_normal(n), rng.standard_normal(n)
        th = q[model.index_AE] + 0.01 * rng.standard_normal(e)
        dth = dq[model.index_AE] + 0.1 * rng.standard_normal(e)
        x = model.join_state(q, dq, th, dth)
        u = 3.0 * rng.standard_normal(model.nu)
        plant.set_state(x)
        np.testing.assert_allclose(plant.get_state(), x, rtol=0, atol=1e-15)
        dx = model.state_derivative(x, u)
        want = np.r_[dx[n:2 * n], dx[2 * n + e:]]
        got = _mj_derivative(plant, x, u)
        # tiny masses (1e-10 kg) on massless moving bodies are the only difference
        assert np.max(np.abs(got - want)) <= 1e-8 * max(1.0, np.max(np.abs(want)))


def test_mjcf_names_and_parameters():
    problem = ft.load_problem(PROBLEMS / "halfstep13_soft.toml")
    m = mujoco.MjModel.from_xml_string(to_mjcf(problem))
    joints = {j.name: j for j in problem.robot.joints}
    for nm, j in joints.items():
        if j.type == "AE":
            th = m.joint(nm + "_theta")
            xi = m.joint(nm + "_xi")
            assert th.armature[0] == pytest.approx(j.motor.I / j.motor.S)
            assert m.dof_damping[th.dofadr[0]] == pytest.approx(j.motor.B / j.motor.S)
            assert m.jnt_stiffness[xi.id] == pytest.approx(j.stiffness)
            assert m.dof_damping[xi.dofadr[0]] == pytest.approx(j.damping)
            assert m.actuator(nm).gear[0] == pytest.approx(1.0 / j.motor.S)
            assert m.actuator(nm).trnid[0] == th.id
        elif j.type == "LE":
            assert m.jnt_stiffness[m.joint(nm).id] == pytest.approx(j.stiffness)
            assert m.qpos_spring[m.joint(nm).qposadr[0]] == pytest.approx(j.q_locked)
        elif j.type == "AR":
            assert m.actuator(nm).trnid[0] == m.joint(nm).id
        else:   # LR: a body without a joint
            assert m.body(nm).jntnum[0] == 0
    assert m.nu == len(problem.robot.motor_names)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4


def test_export_mjcf_cli(tmp_path):
    out = tmp_path / "h13.xml"
    r = subprocess.run([sys.executable, "-m", "flexitraj.cli", "export-mjcf",
                        str(PROBLEMS / "halfstep13.toml"), "--floor", "-o", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.joint("stance_sole").type[0] == mujoco.mjtJoint.mjJNT_FREE
    r = subprocess.run([sys.executable, "-m", "flexitraj.cli", "export-mjcf",
                        str(PROBLEMS / "halfstep13.toml"), "-o", str(tmp_path / "no" / "x.xml")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "--output" in r.stderr and r.stderr.count("\n") == 1


# ------------------------------------------------------------ closed-loop agreement
_REFS: dict = {}


def _references(name):
    """Both references of a problem, synthesized once per test module."""
    if name not in _REFS:
        problem = ft.load_problem(PROBLEMS / f"{name}.toml")
        rigid = ft.synthesize(problem, reference="rigid")
        elastic = ft.synthesize(problem, reference="elastic", warm_start=rigid)
        _REFS[name] = (problem, {"rigid": rigid, "elastic": elastic})
    return _REFS[name]


# _references("halfstep13") and _references("halfstep13_soft"): the same problems and
# solves as the ocp tests', shared, each solved once per run (tests/conftest.py)
@pytest.fixture(scope="module")
def halfstep13(halfstep13_problem, halfstep13_rigid, halfstep13_elastic):
    return halfstep13_problem, {"rigid": halfstep13_rigid, "elastic": halfstep13_elastic}


@pytest.fixture(scope="module")
def halfstep13_soft(soft_problem, soft_rigid, soft_elastic):
    return soft_problem, {"rigid": soft_rigid, "elastic": soft_elastic}


def _agreement(problem, ref):
    a = ft.simulate(problem, ref)
    b = ft.simulate(problem, ref, plant="mujoco")
    assert a.success and b.success, (a.message, b.message)
    assert b.plant == "mujoco" and a.plant == "flexitraj"
    assert a.t[-1] == pytest.approx(0.75) and len(a.t) == len(b.t)
    assert np.max(np.abs(a.q - b.q)) <= 1e-6
    assert np.max(np.abs(a.zmp - b.zmp)) <= 1e-5          # 0.01 mm
    return a, b


@pytest.mark.parametrize("kind", ["rigid", "elastic"])
def test_welded_mujoco_agrees_halfstep13(halfstep13, kind):
    problem, refs = halfstep13
    _agreement(problem, refs[kind])


def test_welded_mujoco_agrees_with_a_push(halfstep13):
    """A push at the pelvis (xfrc_applied in MuJoCo, the F input in flexitraj), starting
    and stopping off the substep grid."""
    problem, refs = halfstep13
    push = ft.Push(point="pelvis", wrench=[30.0, 10.0, 0.0, 0.0, 0.0, 2.0], start=0.2001,
                   stop=0.30037)
    a = ft.simulate(problem, refs["elastic"], push=push)
    b = ft.simulate(problem, refs["elastic"], push=push, plant="mujoco")
    assert a.success and b.success
    assert np.max(np.abs(a.q - b.q)) <= 1e-6
    assert np.max(np.abs(a.zmp - b.zmp)) <= 1e-5
    # the push did something: the ZMP moved by millimetres
    c = ft.simulate(problem, refs["elastic"])
    assert np.max(np.abs(a.zmp - c.zmp)) > 1e-3


@pytest.mark.parametrize("kind", ["rigid", "elastic"])
def test_welded_mujoco_agrees_halfstep13_soft(halfstep13_soft, kind):
    """LE sole joints and ten AE joints."""
    problem, refs = halfstep13_soft
    _agreement(problem, refs[kind])


# ------------------------------------------------------------------------- floor
@pytest.fixture(scope="module")
def floor_runs(halfstep13):
    problem, refs = halfstep13
    return {k: ft.simulate(problem, r, plant="mujoco-floor") for k, r in refs.items()}


def test_floor_elastic_reference_stands(halfstep13, floor_runs):
    """The elastic reference on the floor: the robot stands (no fall, the CoP in the sole,
    the stance foot within 10 mrad of flat)."""
    problem, _ = halfstep13
    sim = floor_runs["elastic"]
    assert sim.success, sim.message
    assert not sim.fell
    assert np.all(np.isfinite(sim.cop))
    foot = problem.robot.foot     # the CoP on the sole, up to its edge (the contact points
    # of a box sole tilting about its edge lie up to 1.7 mm beyond it: measured)
    assert np.all(np.abs(sim.cop - np.asarray(foot.center)) <= np.asarray(foot.size) / 2 + 2.5e-3)
    assert np.max(sim.foot_tilt) <= 1e-2


def test_floor_elastic_reference_keeps_the_foot_flat(halfstep13, floor_runs):
    """The elastic reference keeps the stance foot flat on the floor (tilt <= 1e-3 rad, no
    lift-off, the CoP inside the sole). It needs the swing foot's lift-off
    (``[task] swing_lift``): with the swing sole sliding along the floor (the task bounded
    only the swing point to z >= 0), the stance foot tilted 3.4 mrad."""
    problem, refs = halfstep13
    sim = floor_runs["elastic"]
    assert sim.success, sim.message
    assert sim.plant == "mujoco-floor"
    assert sim.t[-1] == pytest.approx(0.75)
    assert np.max(sim.foot_tilt) <= 1e-3
    assert sim.liftoff_time is None
    assert not sim.fell
    assert np.all(np.isfinite(sim.cop))
    assert np.all(problem.robot.foot.contains(sim.cop))
    # the measured CoP is the ZMP of the contact forces: it follows flexitraj's welded ZMP
    welded = ft.simulate(problem, refs["elastic"])
    assert np.max(np.abs(sim.cop - welded.zmp)) <= 0.02     # m, the floor is not a weld


def test_floor_measurements_are_consistent(halfstep13, floor_runs):
    """CoP on the sole, total contact load = weight at rest, tilt from corner heights."""
    problem, _ = halfstep13
    for kind, sim in floor_runs.items():
        assert sim.success, (kind, sim.message)
        if sim.settle_residual < SETTLE_SPEED:
            # settled at rest: the floor carries the robot's weight
            assert -sim.wrench[0, 2] == pytest.approx(problem.robot.total_mass * 9.81,
                                                      rel=1e-4)
        lo, hi = problem.robot.foot.bounds()
        ok = np.isfinite(sim.cop).all(axis=1)
        # in the sole's frame (it may have slid; tilts are mrad: 1e-4 m of slack)
        rel = np.c_[sim.cop[ok], np.zeros(ok.sum())] - sim.sole_position[ok]
        c = np.einsum("kji,kj->ki", sim.sole_rotation[ok], rel)[:, :2]
        assert np.all(c >= lo - 1e-4) and np.all(c <= hi + 1e-4)
        assert np.allclose(np.hypot(*sim.sole_position[:, :2].T), sim.foot_slip)
    assert floor_runs["elastic"].settle_residual < SETTLE_SPEED
    for sim in floor_runs.values():
        # tilted about a corner, the sole raises its far corner by at most its diagonal
        # times the tilt (the settled contact penetrates by micrometres)
        span = float(np.hypot(*problem.robot.foot.size))
        assert np.all(sim.corner_height <= span * sim.foot_tilt + 1e-4)


def test_compliant_robot_stands_or_falls_by_the_reference():
    """problems/halfstep13_compliant.toml (AE joints 10x softer): on the floor the rigid
    reference tips the stance foot over its edge and the robot falls; the elastic
    reference keeps the foot flat and the robot stands."""
    problem, refs = _references("halfstep13_compliant")
    rigid = ft.simulate(problem, refs["rigid"], plant="mujoco-floor")
    elastic = ft.simulate(problem, refs["elastic"], plant="mujoco-floor")
    assert rigid.success and elastic.success, (rigid.message, elastic.message)
    assert rigid.fell and rigid.fall_time is not None and rigid.fall_time <= 0.75
    assert np.max(rigid.foot_tilt) > 0.2
    assert not elastic.fell and elastic.fall_time is None
    assert np.max(elastic.foot_tilt) <= 1e-3 and elastic.liftoff_time is None
    assert np.all(problem.robot.foot.contains(elastic.cop))


def test_bad_plant_and_friction_are_input_errors():
    problem = ft.load_problem(PROBLEMS / "halfstep13.toml")
    with pytest.raises(ValueError, match="plant"):
        ft.simulate(problem, None, plant="bullet")
    with pytest.raises(ft.ProblemError, match="friction"):
        ft.load_problem(PROBLEMS / "halfstep13.toml", overrides=["simulation.friction=-1.0"])
    p = ft.load_problem(PROBLEMS / "halfstep13.toml", overrides=["simulation.friction=0.4"])
    m = mujoco.MjModel.from_xml_string(to_mjcf(p, floor=True))
    assert np.allclose(m.pair_friction[:, :2], 0.4)


def test_unstable_mujoco_run_is_a_failure(halfstep13, tmp_path, monkeypatch):
    """RK4 at 1 ms cannot hold the stiff spring modes: never a good-looking result."""
    from flexitraj.simulation.mujoco_loop import simulate_mujoco
    monkeypatch.chdir(tmp_path)               # MuJoCo logs its warnings to MUJOCO_LOG.TXT
    problem, refs = halfstep13
    bad = simulate_mujoco(problem, refs["elastic"], substeps=1)
    assert not bad.success and bad.status in ("diverged", "mujoco_warning")
    assert bad.t_fail is not None and bad.t[-1] < 0.75
    with pytest.raises(ft.SolverError) as exc:
        simulate_mujoco(problem, refs["elastic"], substeps=1, floor=True)
    assert exc.value.status == "mujoco_warning"


def test_floor_run_saves_and_loads(halfstep13, tmp_path):
    problem, refs = halfstep13
    sim = ft.simulate(problem, refs["elastic"], plant="mujoco-floor", duration=0.05)
    back = ft.load(ft.save(sim, tmp_path / "run", problem=problem)).simulation
    assert back.plant == "mujoco-floor" and back.fell is False and back.liftoff_time is None
    np.testing.assert_array_equal(back.cop, sim.cop)
    np.testing.assert_array_equal(back.foot_tilt, sim.foot_tilt)


def test_floor_run_in_3d(halfstep13, floor_runs, tmp_path):
    """The 3D view of a floor run, in memory and loaded: MuJoCo's link positions, each
    joined to its parent (a root to the stance sole), the CoP as its ZMP."""
    pytest.importorskip("meshcat")
    from flexitraj.plots import view
    problem, refs = halfstep13
    sim = floor_runs["elastic"]
    back = ft.load(ft.save({"reference": refs["elastic"], "simulation": sim},
                           tmp_path / "run", problem=problem))
    nj = len(problem.robot.joints)
    for s in (view.simulation_skeleton(sim, refs["elastic"]),
              view.simulation_skeleton(back.simulation, back.reference)):
        np.testing.assert_array_equal(s.nodes[:, :nj], sim.link_positions)
        np.testing.assert_array_equal(s.nodes[:, nj], sim.sole_position)
        np.testing.assert_array_equal(s.zmp, sim.cop)
        assert [tuple(x) for x in s.segments] == \
            [(nj if p < 0 else p, i) for i, p in enumerate(sim.link_parents)]
        assert s.note == "" and s.node_names[:nj] == tuple(j.name for j in problem.robot.joints)
    skel, feet = view.run_scene(back.reference, back.simulation, problem=problem)
    assert "robot under the elastic reference" in view.view_html(skel, footprints=feet)
    # the feet where MuJoCo put them: the stance box on the tilting, lifting sole
    stance, swing = skel[1].soles
    R = np.asarray(sim.sole_rotation)
    c = np.append(problem.robot.foot.center, 0.0)
    np.testing.assert_allclose(stance.center, sim.sole_position + R @ c, atol=1e-12)
    np.testing.assert_allclose(view.rotate(stance.quaternion, np.tile([0, 0, 1.0], (len(R), 1))),
                               R[:, :, 2], atol=1e-9)
    assert swing.name == "swing" and skel[1].xi is not None


def test_floor_figures(halfstep13, floor_runs):
    from flexitraj import plots
    problem, _ = halfstep13
    runs = {f"{k} reference": s for k, s in floor_runs.items()}
    fig = plots.plot_floor(runs, foot=problem.robot.foot)
    assert len(fig.axes) == 3 and len(fig.axes[0].lines) == 2
    fig = plots.plot_floor_stick(runs, frames=4)
    assert len(fig.axes) == 2
    sim = floor_runs["elastic"]
    assert sim.link_positions.shape == (len(sim.t), len(problem.robot.joints), 3)
    # the stick figure's frames are MuJoCo's: at the settled start the right knee stands
    # where flexitraj's kinematics put it for the simulated q (the sole barely moved)
    model = ft.build_model(problem.robot)
    k = problem.robot.joints.index(problem.robot.joint("r_knee"))
    np.testing.assert_allclose(sim.link_positions[0, k],
                               model.frame(sim.q[0], "r_knee")[:3, 3] + sim.sole_position[0],
                               atol=1e-4)


def test_cli_simulate_on_the_floor(halfstep13, tmp_path, capsys):
    """`flexitraj simulate P --reference-result R --plant mujoco-floor`: exit 0, the floor
    rows in the table, the floor arrays in simulation.npz."""
    from flexitraj.cli import parser as cli
    problem, refs = halfstep13
    saved = ft.save(refs["elastic"], tmp_path / "ref", problem=problem)
    rc = cli.main(["simulate", str(PROBLEMS / "halfstep13.toml"), "--reference-result",
                   str(saved), "--plant", "mujoco-floor", "--results", str(tmp_path / "res"),
                   "--run", "floor", "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "max stance-foot tilt (floor)" in out and "fell (floor)" in out
    run = ft.load(tmp_path / "res" / "halfstep13" / "floor")
    assert run.simulation.plant == "mujoco-floor"
    tilt = run.simulation.foot_tilt
    assert tilt.shape == run.simulation.t.shape and np.all(np.isfinite(tilt))
    assert np.max(tilt) <= 1e-2 and not run.simulation.fell
    # the floor run's own figures: the stance foot's tilt and CoP, the stick figures
    figs = tmp_path / "res" / "halfstep13" / "floor" / "figures"
    assert (figs / "floor.png").is_file() and (figs / "floor_stick.png").is_file()
    assert (figs / "fig13_zmp_path.png").is_file()


# ------------------------------------------------------------------ visual geoms
def _link_bodies(m, problem):
    """MuJoCo body ids of the link bodies of the robot's moving joints."""
    return [m.body(j.name).id for j in problem.robot.joints if j.type != "LR"]


@pytest.mark.parametrize("name", ["halfstep13", "halfstep13_soft", "talos_halfstep",
                                  "toytree"])
@pytest.mark.parametrize("floor", [False, True])
def test_mjcf_visual_geoms(name, floor):
    """Every link body has visual geoms (capsules along its segments; boxes for the
    feet), out of contact (contype = conaffinity = 0, group 2), and they change no mass,
    inertia or CoM (compared with the MJCF without them)."""
    problem = ft.load_problem(PROBLEMS / f"{name}.toml")
    if floor and problem.task is None:
        pytest.skip("no swing foot")
    bare = mujoco.MjModel.from_xml_string(to_mjcf(problem, floor=floor, visuals=False))
    xml = to_mjcf(problem, floor=floor)
    m = mujoco.MjModel.from_xml_string(xml)
    visual = np.flatnonzero(m.geom_group == 2)
    assert np.all(m.geom_contype[visual] == 0) and np.all(m.geom_conaffinity[visual] == 0)
    assert np.all(m.geom_group[np.flatnonzero(bare.geom_group == 2)] == 2)
    assert bare.ngeom == m.ngeom - len(visual) and not np.any(bare.geom_group == 2)
    for b in [m.body(j.name).id for j in problem.robot.joints]:   # LR bodies too
        assert np.any(m.geom_bodyid[visual] == b), m.body(b).name
    moving = _link_bodies(m, problem)
    assert len(visual) >= len(moving)
    for attr in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_subtreemass"):
        np.testing.assert_array_equal(getattr(m, attr), getattr(bare, attr), err_msg=attr)
    # the feet: a box on the stance sole and one at the swing point
    boxes = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)
             if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX]
    want = {"stance_sole", "swing_sole"} if floor else {"stance_sole_visual"}
    if problem.task is not None and not floor:
        want.add("swing_sole_visual")
    assert want <= set(boxes)
    # contact pairs only between the floor and the soles
    if floor:
        assert m.npair == 2 and {m.geom(int(g)).name for g in m.pair_geom2} == {
            "stance_sole", "swing_sole"}
    print(f"\n{name} ({'floor' if floor else 'welded'}): {len(visual)} visual geoms on "
          f"{m.nbody - 1} bodies ({len(moving)} moving link bodies), MJCF "
          f"{len(xml)} characters")


def test_visual_geoms_change_no_run(halfstep13, monkeypatch):
    """A short welded run and a short floor run give the same results with and without
    the visual geoms (to round-off)."""
    import functools
    import flexitraj.simulation.mujoco_plant as plant_module
    problem, refs = halfstep13
    runs = {}
    for visuals in (True, False):
        monkeypatch.setattr(plant_module, "to_mjcf",
                            functools.partial(to_mjcf, visuals=visuals))
        runs[visuals] = [ft.simulate(problem, refs["elastic"], plant=plant, duration=0.05)
                         for plant in ("mujoco", "mujoco-floor")]
    for a, b in zip(runs[True], runs[False]):
        assert a.success and b.success, (a.message, b.message)
        for attr in ("q", "theta", "u", "wrench", "zmp"):
            np.testing.assert_allclose(getattr(a, attr), getattr(b, attr), rtol=0,
                                       atol=1e-12, err_msg=attr)
    a, b = runs[True][1], runs[False][1]
    np.testing.assert_allclose(a.cop, b.cop, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.foot_tilt, b.foot_tilt, rtol=0, atol=1e-12)
