use feasible::driving::*;
use feasible::learn::format_table;
fn main() {
    let a: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let mut sc = DrivingScenario::load("overtaking").unwrap();
    sc.training.svm_c = a[0];
    sc.training.negative_weight = a[1];
    for c in sc.training.schedule.iter_mut() { c.train = a[2] as usize; }
    sc.training.horizon = a[3] as usize;
    sc.gains.p_h = a[4];
    for seed in [1u64, 2, 3] {
        let m = train_overtaking(&sc, seed, &|_| {}).unwrap();
        println!("{}", format_table(&m.table, &m.evaluation));
        let (_, r) = simulate_overtaking(&sc, Some(&m)).unwrap();
        println!("seed {seed}: {} ok={}", r.summary(), r.succeeded(28.0));
    }
}
