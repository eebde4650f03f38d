"""Identification of the springs (flexitraj.identification): known stiffness and damping
recovered from simulated data, the ZOH half-sample shift, bad data refused on one line.

The true values are set away from the problem's (``--set``) and the identification is
given the problem as written, so an estimate cannot come from the problem file.
"""
from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

import flexitraj as ft
from flexitraj.cli import parser as cli
from flexitraj.identification import from_simulation, identify, load_measurements
from flexitraj.identification.measurements import Measurements
from flexitraj.identification.experiment import excite
from flexitraj.identification.signals import derivatives, encoder_noise, zoh_shift

from paths import PROBLEMS

PENDULUM = PROBLEMS / "pendulum1.toml"
HALFSTEP13 = PROBLEMS / "halfstep13.toml"
#: the pendulum's true spring, away from the file's C = 100 N m/rad, Bxi = 1 N m s/rad
C_TRUE, B_TRUE = 150.0, 1.5


@pytest.fixture(scope="module")
def pendulum_run():
    true = ft.load_problem(PENDULUM, overrides=[f"joints.hinge.stiffness={C_TRUE}",
                                                f"joints.hinge.damping={B_TRUE}"])
    return ft.load_problem(PENDULUM), excite(true, duration=3.0)


def test_one_joint_recovered_from_its_own_simulation(pendulum_run):
    """Noise-free data of the 1-DOF AE pendulum: both least-squares methods recover the
    true C and Bxi, not the problem file's."""
    problem, run = pendulum_run
    assert run.success and run.simulation.plant == "flexitraj"
    for method, tol_c, tol_b in (("ls-joint", 1e-3, 1e-2), ("ls-motor", 1e-3, 2e-2)):
        res = identify(problem, run.measurements, method=method)
        est = res.estimate("hinge")
        assert res.success and est.identified and est.nominal_stiffness == 100.0
        assert est.stiffness == pytest.approx(C_TRUE, rel=tol_c), method
        assert est.damping == pytest.approx(B_TRUE, rel=tol_b), method
        # the standard deviations are honest: the error is within a few of them
        assert abs(est.stiffness - C_TRUE) < 5 * est.stiffness_std + 1e-4 * C_TRUE


def test_zoh_half_sample_shift_unbiases_the_motor_equation(pendulum_run):
    """u_k is held over [t_k, t_k+1): without the half-sample shift the motor equation's
    damping estimate is far off (the voltage half a period late), with it it is not;
    the joint equation does not read u and does not care."""
    problem, run = pendulum_run
    shifted = identify(problem, run.measurements, method="ls-motor").estimate("hinge")
    late = identify(problem, run.measurements, method="ls-motor", shift=False).estimate("hinge")
    assert abs(shifted.damping / B_TRUE - 1) < 0.02
    assert abs(late.damping / B_TRUE - 1) > 0.5
    joint = identify(problem, run.measurements, method="ls-joint", shift=False).estimate("hinge")
    assert joint.damping == pytest.approx(B_TRUE, rel=1e-2)


def test_difference_operators_and_shift_are_exact_where_they_should_be():
    """The compact second difference of a cubic is exact, the central first difference
    off by its known term; the shift of a held input is the
    mean of the two periods around t_k; the noise estimate finds white noise."""
    dt = 1e-3
    t = np.arange(200) * dt
    x = (2 * t ** 3 - t ** 2)[:, None]
    d1, d2 = derivatives(x, dt)
    np.testing.assert_allclose(d2[1:-1, 0], 12 * t[1:-1] - 2, rtol=0, atol=1e-9)
    # the central first difference: exact but for the third derivative times dt^2 / 6
    np.testing.assert_allclose(d1[1:-1, 0], 6 * t[1:-1] ** 2 - 2 * t[1:-1] + 2 * dt ** 2,
                               rtol=0, atol=1e-9)
    u = np.arange(5.0)[:, None]
    np.testing.assert_array_equal(zoh_shift(u)[1:, 0], [0.5, 1.5, 2.5, 3.5])
    rng = np.random.default_rng(1)
    assert encoder_noise(np.sin(t)[:, None] + 1e-5 * rng.standard_normal((200, 1))) \
        == pytest.approx(1e-5, rel=0.15)


def test_humanoid_recovered_from_a_short_run():
    """halfstep13 (six AE joints), 2 s of excitation on flexitraj's plant with springs
    10 % stiffer and 20 % more damped than the problem file's, encoders with 1 µrad of
    noise: the joints the excitation moves are recovered; the ZMP stayed in the foot."""
    names = ("r_knee", "r_hip_y", "r_hip_x", "l_hip_x", "l_ankle_y", "l_ankle_x")
    true = ft.load_problem(HALFSTEP13, overrides=[
        *(f"joints.{nm}.stiffness=2.2e4" for nm in names),
        *(f"joints.{nm}.damping=36.0" for nm in names)])
    run = excite(true, duration=2.0, noise=1e-6, seed=3)
    assert run.success
    foot = true.robot.foot
    zmp = run.simulation.zmp
    assert np.all(np.abs(zmp - foot.center) <= 0.5 * np.asarray(foot.size))
    problem = ft.load_problem(HALFSTEP13)
    for method in ("ls-joint", "ls-motor"):
        res = identify(problem, run.measurements, method=method)
        assert [j.joint for j in res.joints] == list(names)
        for nm in names[:4]:                  # knee and hips: well excited
            est = res.estimate(nm)
            assert est.identified, (method, nm)
            assert est.stiffness == pytest.approx(2.2e4, rel=0.01), (method, nm)
            assert est.damping == pytest.approx(36.0, rel=0.15), (method, nm)
        for j in res.joints:                  # what is reported identified is right
            if j.identified:
                assert abs(j.stiffness / 2.2e4 - 1) < 0.05, (method, j.joint)
    toml = tomllib.loads(res.toml())
    assert toml["joints"]["r_knee"]["stiffness"] == pytest.approx(res.estimate("r_knee").stiffness,
                                                                  rel=1e-5)
    # the identified robot: the estimates where identified, the rest as in the problem
    robot = res.robot(problem.robot)
    joints = {j.name: j for j in robot.joints}
    assert joints["r_knee"].stiffness == pytest.approx(res.estimate("r_knee").stiffness)


def _data(m: Measurements, **changes) -> Measurements:
    return dataclasses.replace(m, **changes)


def test_bad_data_is_refused_naming_what_is_wrong(pendulum_run):
    problem, run = pendulum_run
    m = run.measurements
    q = np.array(m.q)
    q[10, 0] = np.nan
    with pytest.raises(ft.ProblemError, match=r"^q: 1 values are not finite"):
        identify(problem, _data(m, q=q))
    with pytest.raises(ft.ProblemError, match=r"^theta: expected shape \(3001, 1\)"):
        identify(problem, _data(m, theta=m.theta[:-1]))
    with pytest.raises(ft.ProblemError, match=r"^t: too short: 20 samples"):
        identify(problem, _data(m, t=m.t[:20], q=m.q[:20], theta=m.theta[:20], u=m.u[:20]))
    with pytest.raises(ft.ProblemError, match="joint_names: the data's joints"):
        identify(problem, _data(m, joint_names=("elbow",)))
    still = np.tile(m.q[:1], (len(m.t), 1))
    with pytest.raises(ft.ProblemError, match="^hinge: the data do not excite joint hinge"):
        identify(problem, _data(m, q=still, theta=np.tile(m.theta[:1], (len(m.t), 1)),
                                u=np.tile(m.u[:1], (len(m.t), 1))))
    with pytest.raises(ft.ProblemError, match="^method: expected one of"):
        identify(problem, m, method="kalman")


def test_cli_excite_identify_and_bad_input(tmp_path, capsys):
    """excite writes a run folder, identify a TOML snippet that names the true values; a
    missing or broken data file, or an existing folder, is a one-line error and exit 2."""
    run = tmp_path / "run"
    sets = ["--set", f"joints.hinge.stiffness={C_TRUE}", "--set", f"joints.hinge.damping={B_TRUE}"]
    assert cli.main(["excite", str(PENDULUM), "--out", str(run), "--duration", "2",
                     "--noise", "1e-6", "--quiet", *sets]) == 0
    m = load_measurements(run)
    assert m.noise == 1e-6 and m.q.shape == (2001, 1)
    assert cli.main(["identify", str(PENDULUM), "--data", str(run), "--method", "ls-joint",
                     "--no-figures"]) == 0
    snippet = tomllib.loads((run / "identified-ls-joint.toml").read_text())
    assert snippet["joints"]["hinge"]["stiffness"] == pytest.approx(C_TRUE, rel=5e-3)
    capsys.readouterr()
    # an existing folder without --force
    assert cli.main(["excite", str(PENDULUM), "--out", str(run), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("flexitraj: error: ") and "--out" in err and "\n" not in err
    # no data there
    assert cli.main(["identify", str(PENDULUM), "--data", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no such measurements file" in err and "\n" not in err
    # a broken file: named, with the array
    bad = tmp_path / "bad"
    bad.mkdir()
    arrays = dict(np.load(run / "measurements.npz"))
    arrays["u"] = arrays["u"][:, :0]
    np.savez(bad / "measurements.npz", **arrays)
    assert cli.main(["identify", str(PENDULUM), "--data", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"{bad / 'measurements.npz'}: u: expected shape (2001, 1)" in err
    (bad / "measurements.npz").write_text("not an npz")
    assert cli.main(["identify", str(PENDULUM), "--data", str(bad)]) == 2
    assert "not a measurements file" in capsys.readouterr().err


def test_measurements_round_trip_and_noise(tmp_path, pendulum_run):
    _, run = pendulum_run
    m = from_simulation(run.simulation, noise=1e-4, quantization=1e-5, seed=7)
    e = m.q - run.simulation.q
    assert 0.8e-4 < np.std(e) < 1.2e-4
    np.testing.assert_allclose(m.q / 1e-5, np.round(m.q / 1e-5), rtol=0, atol=1e-6)
    back = load_measurements(m.save(tmp_path / "m.npz"))
    np.testing.assert_array_equal(back.q, m.q)
    assert back.noise == 1e-4 and back.joint_names == m.joint_names


def _scaled_masses(problem, factor):
    robot = problem.robot.with_joints([dataclasses.replace(j, mass=j.mass * factor,
                                                           inertia=np.asarray(j.inertia) * factor)
                                       for j in problem.robot.joints])
    return dataclasses.replace(problem, robot=robot)


def test_output_error_and_a_wrong_mass():
    """1e-5 rad of encoder noise on the pendulum: output error recovers C and Bxi within
    its standard deviations. With the link mass 5 % too high in the model, the joint
    equation's C and Bxi are 5 % high (P scales with the mass), the motor equation's are
    not, output error's are biased unless it fits the mass factor, which then comes out
    1 / 1.05."""
    true = ft.load_problem(PENDULUM, overrides=[f"joints.hinge.stiffness={C_TRUE}",
                                                f"joints.hinge.damping={B_TRUE}"])
    run = excite(true, duration=2.0, noise=1e-5, seed=5)
    problem = ft.load_problem(PENDULUM)
    oe = identify(problem, run.measurements, method="output-error")
    est = oe.estimate("hinge")
    assert oe.success and oe.iterations >= 1 and est.equation == "output-error"
    assert abs(est.stiffness - C_TRUE) < 4 * est.stiffness_std
    assert abs(est.damping - B_TRUE) < 4 * est.damping_std
    assert est.stiffness_std < 1e-3 * C_TRUE
    heavy = _scaled_masses(problem, 1.05)
    joint = identify(heavy, run.measurements, method="ls-joint").estimate("hinge")
    motor = identify(heavy, run.measurements, method="ls-motor").estimate("hinge")
    assert joint.stiffness / C_TRUE == pytest.approx(1.05, abs=2e-3)
    assert joint.damping / B_TRUE == pytest.approx(1.05, abs=2e-2)
    assert motor.stiffness / C_TRUE == pytest.approx(1.0, abs=5e-3)
    biased = identify(heavy, run.measurements, method="output-error").estimate("hinge")
    assert abs(biased.stiffness / C_TRUE - 1) > 0.01
    free = identify(heavy, run.measurements, method="output-error", mass_scale=True)
    assert free.mass_scale == pytest.approx(1 / 1.05, rel=1e-3)
    assert free.estimate("hinge").stiffness == pytest.approx(C_TRUE, rel=1e-3)
    assert free.estimate("hinge").damping == pytest.approx(B_TRUE, rel=1e-2)
