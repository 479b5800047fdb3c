"""The report's known-limitations section: what the benchmark does not model or measure."""

from __future__ import annotations

KNOWN_LIMITATIONS = (
    "The arm is a public stand-in of the same lineage as the TRIDENT arm (the MARIS arm's "
    "joint limits with a reconstructed chain), not the TRIDENT arm itself.",
    "The dynamic control layer is MuJoCo's velocity servos plus an integral term on the "
    "vehicle, not the paper's dynamic control layer (section 5).",
    "Hydrodynamics: MuJoCo's inertia-box quadratic drag with added mass on the vehicle's "
    "degrees of freedom; no thruster dynamics beyond saturation.",
    "Vision is analytic (pose from the simulator with noise, dropouts, cone and ray-tested "
    "occlusion), not image processing.",
    "Timing covers Method.solve only (wall and thread CPU time), measured in Python on this "
    "machine with one BLAS thread per worker and one worker pinned per core; Stack building "
    "(kinematics and objectives) is shared by all methods and excluded.",
    "Constraint violations are measured on the objective values the controller computed from "
    "its estimate; for the arm objectives the estimate is the encoder reading. Joint-stop "
    "penetration uses the true joint angles.",
    "The exact methods (hqp_daqp, the cascades) and the fidelity oracle are exact or failed, "
    "not always successful: on the 1000-problem hard generator of the tests they say ok=False "
    "on 2.6 % (hqp_daqp) to 46 % (cascade_qp.osqp) of the problems whose reference is "
    "confirmed, never a wrong answer reported as exact; a closed-loop tick that fails ends "
    "its run with the reason.",
    "The vehicle-motion level (eq. 45) of simetti is near exact, not exact: the direction "
    "scaling's floor (eta times the objective's norm) leaves its weak directions at the edge "
    "of the damping (|v| about 1e-5 m/s where the exact level gives 0).",
    "The DP coordinator's compensation is exact away from conflicts and ill-conditioning "
    "(leak below 1e-14 on those ticks); with it, each 10 Hz change of the measured vehicle "
    "velocity enters the arm's command at full gain, so simetti_dp's largest joint-rate steps "
    "are on vehicle ticks.",
    "The committed results cover the paper, continuity and transitions suites with one seed; "
    "the standard suite (every scenario, 3 seeds) and the Monte Carlo suite are not "
    "committed: run them with `python -m bench run --suite standard`.",
    "The elbow angle of eq. (6), psi = atan2(e_y, e_x) of the elbow seen from the arm base, "
    "is undefined when the elbow passes the arm base's vertical (|e_xy| -> 0): |psi| then "
    "swings by up to pi for a millimetre of motion (harbour, simetti_dp, t = 56.1 s: 0.1 to "
    "2.8 rad while |e_xy| goes through 0.02 mm), and those ticks count as elbow-angle band "
    "excursions and violations although the arm barely moves.",
    "The paper-claims section checks simetti and simetti_dp only; the seed's variants "
    "(simetti.paper, simetti.binary) appear in the tables, not in the claims.",
)
