"""Marinho & Adorno 2022's reference adaptive controller on its own example (VS050: 6 DoF, 36
parameters, 36 VFIs), built through its Python bindings (PyPI ``marinholab-papers-tro2022-
adaptivecontrol`` 25.6.0.50, bench-only), for side-by-side timing of
``AdaptiveController.compute_setpoint_control_signal``.

The set-up follows the example shipped with the installed package (the Python example of its
README, i.e. the headless ``SimulatorDummy`` version of ``src/adaptive_control_example.cpp``):

* ideal VS050 kinematics on the scene's ``VS050_reference_frame``, effector
  r + ½ε k 0.15688 r with r = cos(−π/4) + i sin(−π/4), for both the "real" robot (gives y) and
  the estimated one;
* parameter boundaries base ±0.1 m/±20°, effector ±0.01 m/±5°, DH ±1 mm/±1° (36 parameters);
* joint-velocity limits ±0.1 rad/s on the estimated robot;
* gains of that version: Pose measurements, η = 20, η_vfi = 5, w_vfi = 0.02, λ = 0.01,
  T = 0.08 s, reference timeout 60 s;
* 36 VFIs: six tool spheres (radii 0.04, 4 × 0.015, 0.075 m) against the four walls
  (planes, safe distance radius + 0.02 m) and two tubes (lines, squared safe distance
  (radius + 0.02)²), the spheres placed at ``fkm(q_init, i)`` and attached to the end effector
  through conj(x̂)·sphere, primitives expressed in the world frame (empty reference name);
* the estimate made "wrong but plausible" as the example does: parameters drawn uniformly in
  their boundaries (``np.random.seed(0)``, as the README's example), rejecting draws whose x̂
  penetrates an obstacle (−1 mm for planes, −1e−5 m² for lines).

``call()`` is the example's first control step: strategy FULL, q = q_init, xd = ``xd0``,
y = real fkm(q_init), â = the randomized estimate. It is stateless, so every timed call solves
the same QP. ``closed_loop(steps)`` runs the example's loop (q += u_q T, â += u_a T) to check
that later steps stay feasible (800 steps over xd0 then xd1 were checked to succeed).

Why the previous version failed (``Unable to solve quadratic program``): ``AdaptiveController``
keeps only a C++ reference to its ``Example_SimulationParameters``; the Python object was a local
of ``build()``, so it was collected once ``build()`` returned and the controller read freed memory
(garbage gains/measure space). The parameters (with the robot, scene and VFIs) are now pinned
for the controller's lifetime. Two fidelity bugs were fixed as well: the VFIs used ``"x_hat"`` as
reference name, which expresses the walls/tubes in the frame of the scene's ``x_hat`` object
instead of the world frame fkm is in, and the sphere offsets were taken relative to the dummy
scene's ``x_hat`` (the flange, without effector) instead of fkm(q_init) as the example sets it.
The old version also dropped the 12 VFIs violated in that wrong geometry; none is dropped now.
Gains/limits are those of the installed version (the older C++ example used η_vfi = 0.5,
λ = 0.001, T = 0.02 s, ±0.01 rad/s).

Deviations from the reference example: no simulated clock/sleeping and no second
(TASK_ONLY) run; ``call()`` times a single step at a fixed state rather than the moving loop;
the randomization uses NumPy's generator (seed 0) as the package's Python example does, not
the C++ ``Eigen::VectorXd::Random``. At the nominal (ideal) parameters one VFI
(tool_sphere_6 vs cube_40x40_wall_1) is violated by 29 mm at q_init; the example's rejection
sampling of the initial estimate is what makes the start feasible, as in the reference.
"""

from __future__ import annotations

import numpy as np

_WALLS = ("cube_40x40_wall_1", "cube_40x40_wall_2", "cube_40x40_wall_3", "cube_40x40_wall_4")
_TUBES = ("cube_40x40_tube_1", "cube_40x40_tube_2")
_SPHERES = (("tool_sphere_1", 0.04), ("tool_sphere_2", 0.015), ("tool_sphere_3", 0.015),
            ("tool_sphere_4", 0.015), ("tool_sphere_5", 0.015), ("tool_sphere_6", 0.075))


def _robot(m, base, effector):
    """VS050 ideal kinematics with the example's parameter space (36 parameters)."""
    PT = m._core._ParameterSpaceEDH.Example_ParameterType
    Par = m._core._ParameterSpaceEDH.Example_Parameter
    robot = m.SimulatorDummy.vs050_raw_kinematics()
    robot.set_base_frame(base)
    robot.set_effector_frame(effector)
    bl, ba, el, ea, opl, opa = 0.1, np.deg2rad(20), 0.01, np.deg2rad(5), 0.001, np.deg2rad(1)
    bp, ep = robot.get_base_parameters(), robot.get_effector_parameters()
    space = []
    for k, t in enumerate((PT.base_x, PT.base_y, PT.base_z, PT.base_alpha, PT.base_beta, PT.base_gamma)):
        w = bl if k < 3 else ba
        space.append(Par(-1, t, bp[k].value_, bp[k].value_ - w, bp[k].value_ + w))
    for j in range(6):
        for t, get, w in ((PT.theta, robot.get_theta, opa), (PT.d, robot.get_d, opl),
                          (PT.a, robot.get_a, opl), (PT.alpha, robot.get_alpha, opa)):
            v = get(j)
            space.append(Par(j, t, v, v - w, v + w))
    for k, t in enumerate((PT.eff_x, PT.eff_y, PT.eff_z, PT.eff_alpha, PT.eff_beta, PT.eff_gamma)):
        w = el if k < 3 else ea
        space.append(Par(6, t, ep[k].value_, ep[k].value_ - w, ep[k].value_ + w))
    robot.set_parameter_space(space)
    return robot


def _setup():
    import marinholab.papers.tro2022.adaptive_control as m
    from dqrobotics import E_, conj, i_, k_

    sim = m.SimulatorDummy()
    sim.load_reference_scene()
    q_init = np.asarray(sim.get_configuration_space_positions(), dtype=float)
    base = sim.get_object_pose("VS050_reference_frame")
    r = np.cos(-np.pi / 4) + i_ * np.sin(-np.pi / 4)
    effector = r + 0.5 * E_ * k_ * 0.15688 * r
    real = _robot(m, base, effector)
    est = _robot(m, base, effector)
    lo, hi = (np.asarray(b, dtype=float) for b in est.get_parameter_space_boundaries())
    n = est.get_dim_configuration_space()
    est.set_upper_q_dot_limit(0.1 * np.ones(n))
    est.set_lower_q_dot_limit(-0.1 * np.ones(n))

    # VFIs: spheres placed on the estimated robot at q_init, rigidly attached to the effector
    sim.set_object_pose("x_hat", est.fkm(q_init))
    for i in range(6):
        sim.set_object_pose(f"tool_sphere_{i + 1}", est.fkm(q_init, i))
    x_hat = sim.get_object_pose("x_hat")
    vfis = []
    for name, radius in _SPHERES:
        rel = conj(x_hat) * sim.get_object_pose(name)
        for wall in _WALLS:
            vfis.append(m.VFI(wall, name, m.Primitive.Plane, sim, radius + 0.02,
                              m.VFI_Direction.FORBIDDEN_ZONE, 7, rel, ""))
        for tube in _TUBES:
            vfis.append(m.VFI(tube, name, m.Primitive.Line, sim, (radius + 0.02) ** 2,
                              m.VFI_Direction.FORBIDDEN_ZONE, 7, rel, ""))
    for v in vfis:
        v.initialize()

    # initial estimate: wrong but plausible (rejection sampling, as the example)
    rng = np.random.RandomState(0)
    for _ in range(100_000):
        w = (rng.rand(lo.size) + 1.0) * 0.5
        est.set_parameter_space_values(w * lo + (1.0 - w) * hi)
        xh = est.fkm(q_init)
        if all(v.get_distance_error(xh) >= (-0.001 if v.get_distance_type() == m.VFI_DistanceType.EUCLIDEAN
                                            else -0.00001) for v in vfis):
            break
    else:
        raise RuntimeError("no plausible initial parameter estimate found")
    a_init = np.asarray(est.get_parameter_space_values(), dtype=float)

    params = m.Example_SimulationParameters(m.MeasureSpace.Pose, 20.0, 5.0, 0.02, 0.01, 0.08, 60.0)
    ctrl = m.AdaptiveController(est, params)
    # the bindings do not keep the arguments alive (the controller keeps a reference to
    # ``params``; a collected one makes the QP garbage/infeasible), so pin them on the controller
    keep = (params, est, sim, vfis)
    xds = (sim.get_object_pose("xd0"), sim.get_object_pose("xd1"))
    return m, sim, real, est, (ctrl, keep), vfis, q_init, a_init, xds, params.sampling_time_sec


def build():
    m, _sim, real, est, (ctrl, keep), vfis, q, a_hat, xds, _T = _setup()
    est.set_parameter_space_values(a_hat)
    xd, y = xds[0], real.fkm(q)

    def call():
        _ = keep  # held by the closure for the controller's lifetime
        return ctrl.compute_setpoint_control_signal(m.Example_AdaptiveControlStrategy.FULL, q, xd, y, vfis)

    return call, est.get_dim_parameter_space(), len(vfis)


def closed_loop(steps_per_target: int = 25) -> int:
    """Run the example's loop over xd0 then xd1; return the number of successful steps."""
    m, _sim, real, est, (ctrl, _keep), vfis, q, a_hat, xds, T = _setup()
    q, a_hat, done = q.copy(), a_hat.copy(), 0
    for xd in xds:
        for _ in range(steps_per_target):
            uq, ua, *_ = ctrl.compute_setpoint_control_signal(
                m.Example_AdaptiveControlStrategy.FULL, q, xd, real.fkm(q), vfis)
            a_hat = a_hat + np.asarray(ua, dtype=float) * T
            est.set_parameter_space_values(a_hat)
            q = q + np.asarray(uq, dtype=float) * T
            done += 1
    return done


if __name__ == "__main__":
    f, p, nv = build()
    out = f()
    print(p, nv, [np.asarray(o).shape for o in out[:2]], "closed-loop steps ok:", closed_loop())
