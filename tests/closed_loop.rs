//! The default closed loop against the paper's (`docs/method.md`, sections 2.1
//! and 4.1) on double integrators written as expressions: a grazing run the
//! paper's loop takes through its disk between samples, a head-on standstill
//! it cannot leave, and the scenario key and flag that pick the controller.
use feasible::api::SimOptions;
use feasible::core::closed_loop::ControllerKind;
use feasible::core::simulate::{Outcome, RunSummary};
use feasible::systems::from_toml;

/// A planar double integrator driven by a PD reference toward `(10, gy)`
/// past a disk of radius 2 at `(5, 0)` (`b = |p - c|^2 - r^2`, gains `p, p`).
fn double_integrator(gy: f64, k: f64, p: f64, closed_loop: &str) -> String {
    format!(
        r#"
system = "expr"
name = "grazing"
dt = 0.1
t_f = 60.0
states = ["px", "py", "vx", "vy"]
controls = ["ax", "ay"]
parameters = {{ gx = 10.0, gy = {gy:?} }}
f = ["vx", "vy", "0", "0"]
g = [["0", "0"], ["0", "0"], ["1", "0"], ["0", "1"]]
start = [0.0, 0.0, 0.0, 0.0]
bounds = {{ lo = [-1.0, -1.0], hi = [1.0, 1.0] }}
reference = ["-{k:?}*(px - gx) - 2*vx", "-{k:?}*(py - gy) - 2*vy"]
{closed_loop}

[goal]
distance = "sqrt((px - gx)^2 + (py - gy)^2)"
radius = 0.2
speed = "sqrt(vx^2 + vy^2)"

[barriers.disk]
parameters = ["cx", "cy", "r"]
b = "(px - cx)^2 + (py - cy)^2 - r^2"
gains = [{p:?}, {p:?}]
clearance = "sqrt((px - cx)^2 + (py - cy)^2) - r"

[[obstacles]]
type = "disk"
params = {{ cx = 5.0, cy = 0.0, r = 2.0 }}
"#
    )
}

fn run(text: &str, controller: Option<ControllerKind>) -> RunSummary {
    let s = from_toml(text, "test.toml").unwrap();
    let opts = SimOptions {
        controller,
        ..SimOptions::default()
    };
    s.simulate(None, &opts).unwrap().facts
}

/// Grazing the disk: the paper's loop crosses it between samples (by about
/// 1e-5 m); the sampled-data check keeps every measured clearance >= 0,
/// without a shortfall, and still arrives.
#[test]
fn sampled_data_check_keeps_a_grazing_run_outside_the_disk() {
    for gy in [0.5, 1.0] {
        let text = double_integrator(gy, 0.2, 3.0, "");
        let paper = run(&text, Some(ControllerKind::Paper));
        assert!(
            paper.min_clearance < -1e-7,
            "gy = {gy}: the paper's loop should graze through: {paper:?}"
        );
        assert_eq!(paper.margin_steps, 0);
        let ours = run(&text, None);
        assert!(ours.min_clearance >= 0.0, "gy = {gy}: {ours:?}");
        assert!(
            ours.margin_steps > 0 && ours.sampled_shortfalls == 0,
            "{ours:?}"
        );
        assert_eq!(ours.outcome, Outcome::Arrived, "{ours:?}");
    }
}

/// Head-on: the PD reference pushes straight into the disk, and the paper's
/// loop comes to rest on it, 7 m short; the escape slides along the disk
/// and arrives, clear.
#[test]
fn escape_resolves_the_head_on_standstill() {
    let text = double_integrator(0.0, 0.2, 1.0, "");
    let paper = run(&text, Some(ControllerKind::Paper));
    assert_eq!(paper.outcome, Outcome::Stalled, "{paper:?}");
    assert!(
        (paper.final_distance.unwrap() - 7.0).abs() < 0.05,
        "{paper:?}"
    );
    assert_eq!(paper.escape_steps, 0);
    let ours = run(&text, None);
    assert_eq!(ours.outcome, Outcome::Arrived, "{ours:?}");
    assert!(
        ours.escape_steps > 0 && ours.min_clearance >= 0.0,
        "{ours:?}"
    );
}

/// `[closed_loop] controller` picks the loop, the option overrides it, and a
/// bad name is refused with the field named.
#[test]
fn scenario_key_picks_the_controller() {
    let paper_file = double_integrator(0.0, 0.2, 1.0, "[closed_loop]\ncontroller = \"paper\"");
    assert_eq!(run(&paper_file, None).outcome, Outcome::Stalled);
    assert_eq!(
        run(&paper_file, Some(ControllerKind::Default)).outcome,
        Outcome::Arrived
    );
    let bad = double_integrator(0.0, 0.2, 1.0, "[closed_loop]\ncontroller = \"fast\"");
    let err = from_toml(&bad, "bad.toml").unwrap_err().to_string();
    assert!(err.contains("controller") && err.contains("fast"), "{err}");
}
