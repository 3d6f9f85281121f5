use feasible::controller::QpOutcome;
use feasible::label::LabelSetting;
use feasible::lp2d::box_lp_feasible;
use feasible::scenario::Scenario;
use feasible::system::unicycle_exact_step;
fn main() {
    let sc = Scenario::load("robot-irregular").unwrap();
    let set = LabelSetting::from_scenario(&sc, Some(60)).unwrap();
    let text = std::fs::read_to_string("tests/data/irregular_h60_labels.csv").unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    for k in [70usize, 81, 85, 133] {
        let r = &rows[k];
        let mut s = set.world_state(&[r[0], r[1], r[2], r[3]]);
        let mut ctl = set.controller();
        for step in 0..60 {
            ctl.build_hard_rows(&s, &set.disks, &[]).unwrap();
            let lp = box_lp_feasible(ctl.hard_rows(), 0.2, 0.5, 1e-9);
            let out = ctl.solve(&s, set.destination, &set.disks, &[]).unwrap();
            match out {
                QpOutcome::Feasible { u, .. } => {
                    if !lp {
                        println!("{k} step {step}: qp ok, lp infeasible");
                    }
                    s = unicycle_exact_step(&s, &u, 0.1);
                }
                QpOutcome::Infeasible => {
                    println!(
                        "{k} step {step}: qp infeasible, lp {lp} state {s:?} rows {:?}",
                        ctl.hard_rows()
                    );
                    break;
                }
            }
        }
    }
}
