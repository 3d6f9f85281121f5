use feasible::driving::*;
fn main() {
    let a: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let mut sc = DrivingScenario::load("overtaking").unwrap();
    sc.gains.p1 = a[0];
    sc.gains.p2 = a[1];
    sc.lane_change.theta_max = a[2];
    sc.lane_change.k_lat = a[3];
    sc.gains.heading_scale = a[4];
    for gap in [10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 50.0, 60.0] {
        sc.other.start[0] = gap;
        let (_, r) = simulate_overtaking(&sc, None).unwrap();
        println!("gap {gap}: {}", r.summary());
    }
    let m = plain_infeasibility(&sc, 20000, 1).unwrap();
    println!("plain in-band infeasibility {:?}", m);
}
