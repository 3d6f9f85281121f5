use feasible::learn::{train, LearnSettings, Combine};
use feasible::label::LabelSetting;
use feasible::scenario::Scenario;
fn main() {
    let name = std::env::args().nth(1).unwrap_or("robot-regular".into());
    let combine = std::env::args().nth(2).unwrap_or("join".into());
    let sc = Scenario::load(&name).unwrap();
    let set = LabelSetting::from_scenario(&sc, None).unwrap();
    let mut ls = if name == "robot-regular" { LearnSettings::table_one() } else { LearnSettings::table_two() };
    ls.combine = if combine == "join" { Combine::Join } else { Combine::Replace };
    let t0 = std::time::Instant::now();
    let tr = train(&set, sc.training.as_ref().unwrap().generalization_band, &ls, 1, &|p, _, _| eprintln!("{p} {:?}", t0.elapsed())).unwrap();
    for r in &tr.table { println!("{:?}", r); }
    println!("{:?}", tr.evaluation);
    println!("time {:?}", t0.elapsed());
}
