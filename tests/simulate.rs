//! Closed-loop behaviour of the shipped scenarios (paper Fig. 4).
use feasible::core::closed_loop::ControllerKind;
use feasible::core::lp2d::box_lp_feasible;
use feasible::core::simulate::Outcome;
use feasible::systems::unicycle::{
    RunSpec, Scenario, circle_row, simulate, speed_rows, trajectory_csv,
};

fn spec(s: &Scenario, relax: bool) -> RunSpec {
    RunSpec {
        start: s.start,
        destination: s.destination,
        seed: 0,
        relax_bounds: relax,
    }
}

/// Fig. 4a: the plain QP goes infeasible near obstacle A before reaching (40, 35).
#[test]
fn plain_qp_goes_infeasible_near_obstacle_a() {
    let mut s = Scenario::load("robot-regular").unwrap();
    s.closed_loop.controller = ControllerKind::Paper;
    let t = simulate(&s, &[], &spec(&s, false)).unwrap();
    let at = t.infeasible_at.expect("the plain QP should go infeasible");
    assert!(at < s.t_f);
    let last = t.steps.last().unwrap();
    let a = s.obstacles[0].at;
    let dist_a = (last.state[0] - a[0]).hypot(last.state[1] - a[1]);
    assert!(dist_a < 7.0 + 7.5, "{dist_a}");
    assert!(last.active.contains(&0));
    // A's row alone (with the speed rows) already has no solution in the box:
    // A is the obstacle that makes the QP infeasible (checked by the exact 2-D LP).
    let lim = s.limits;
    let row_a = circle_row(&last.state, a, 7.0, s.gains.p1, s.gains.p2)
        .unwrap()
        .row;
    let mut rows: Vec<_> = speed_rows(last.state[3], lim.v_min, lim.v_max, s.gains.pv)
        .iter()
        .map(|r| r.row)
        .collect();
    assert!(box_lp_feasible(&rows, lim.u1_max, lim.u2_max, 1e-9));
    rows.push(row_a);
    assert!(!box_lp_feasible(&rows, lim.u1_max, lim.u2_max, 1e-9));
    assert!(t.arrival_time.is_none() && t.final_distance > 1.0);
    let csv = trajectory_csv(&t);
    assert!(csv.starts_with("t,x,y,theta,v,u1,u2,status,active,binding\n"));
    let last_line = csv.lines().last().unwrap();
    assert!(last_line.contains(",,,infeasible,"), "{last_line}");
    // The certificate names A's disk row (obstacle 0) among the blocking rows.
    assert!(
        t.blocking.iter().any(|r| r.kind == "disk" && r.index == 0),
        "{:?}",
        t.blocking
    );
    assert_eq!(t.outcome(), Outcome::Infeasible);
}

/// Fig. 4b: with the control box dropped the run goes to the end.
#[test]
fn relaxed_bounds_run_to_the_end() {
    let s = Scenario::load("robot-regular").unwrap();
    let t = simulate(&s, &[], &spec(&s, true)).unwrap();
    assert!(t.infeasible_at.is_none());
    assert!((t.steps.last().unwrap().t - s.t_f).abs() < 1e-9);
    assert!(t.min_clearance >= 0.0);
    assert!(t.arrival_time.is_some());
    // The controls exceed the box somewhere: that is why the bounded QP fails.
    assert!(
        t.steps
            .iter()
            .filter_map(|st| st.control)
            .any(|u| u[0].abs() > 0.2 + 1e-9 || u[1].abs() > 0.5 + 1e-9)
    );
}

#[test]
fn same_seed_same_bytes() {
    let s = Scenario::load("robot-regular").unwrap();
    let a = trajectory_csv(&simulate(&s, &[], &spec(&s, true)).unwrap());
    let b = trajectory_csv(&simulate(&s, &[], &spec(&s, true)).unwrap());
    assert_eq!(a, b);
}

/// A disk straight between start and destination, sensed from the first step
/// and approached from standstill: the plain CBF–CLF–QP stops in front of it
/// (the heading CLF pulls into the disk, the disk row forbids moving there; 27 m
/// short), and the detour tie-break of the heading CLF takes it around, with
/// every QP feasible and the safe circle kept.
#[test]
fn detour_tie_break_resolves_the_head_on_deadlock() {
    let mut s = Scenario::load("robot-regular").unwrap();
    s.closed_loop.controller = ControllerKind::Paper;
    s.obstacles.truncate(1);
    s.obstacles[0].at = [20.0, 0.0];
    s.start = [8.0, 0.0, 0.0, 0.0];
    s.destination = [40.0, 0.0];
    let run = |s: &Scenario| simulate(s, &[], &spec(s, false)).unwrap();
    let plain = run(&s);
    assert!(
        plain.infeasible_at.is_none()
            && plain.arrival_time.is_none()
            && plain.final_distance > 20.0,
        "{}",
        plain.summary()
    );
    // It stops: the run ends stalled, not "feasible and on its way".
    assert_eq!(plain.outcome(), Outcome::Stalled, "{}", plain.summary());
    assert!(
        plain.summary().starts_with("stalled:"),
        "{}",
        plain.summary()
    );
    s.closed_loop.detour_clearance = Some(5.0);
    s.validate().unwrap();
    let detour = run(&s);
    assert!(detour.succeeded(), "{}", detour.summary());
    // Off again: byte-identical to the plain run (the tie-break is the only change).
    s.closed_loop.detour_clearance = None;
    assert_eq!(trajectory_csv(&run(&s)), trajectory_csv(&plain));
}

/// The same head-on standstill in the default closed loop with the
/// tie-break turned off (`detour_clearance = 0`): the loop detects the
/// standstill and the robot's escape (the heading aimed past the disk's
/// shadow) takes it around, clear; the paper's loop stays stalled.
#[test]
fn default_loop_escapes_the_head_on_standstill() {
    let mut s = Scenario::load("robot-regular").unwrap();
    s.obstacles.truncate(1);
    s.obstacles[0].at = [20.0, 0.0];
    s.start = [8.0, 0.0, 0.0, 0.0];
    s.destination = [40.0, 0.0];
    s.closed_loop.detour_clearance = Some(0.0);
    s.validate().unwrap();
    let ours = simulate(&s, &[], &spec(&s, false)).unwrap();
    let escaped = ours.steps.iter().filter(|st| st.escaping).count();
    assert!(escaped > 0, "{}", ours.summary());
    assert!(ours.succeeded(), "{}", ours.summary());
    s.closed_loop.controller = ControllerKind::Paper;
    let paper = simulate(&s, &[], &spec(&s, false)).unwrap();
    assert_eq!(paper.outcome(), Outcome::Stalled, "{}", paper.summary());
}

/// A negative activation clearance is refused when the scenario is validated.
#[test]
fn negative_detour_clearance_is_refused() {
    let mut s = Scenario::load("robot-irregular").unwrap();
    s.closed_loop.detour_clearance = Some(-1.0);
    let err = s.validate().unwrap_err().to_string();
    assert!(err.contains("closed_loop.detour_clearance"), "{err}");
}
