//! Time-varying dynamics written as expressions against closed forms: the
//! integration of `f(x, t)` and the HOCBF row of relative degree 2 whose
//! chain differentiates `f` in `t`.

use super::{SystemSpec, compile_typed};
use crate::core::system::ControlAffine;
use crate::systems::parse_toml;

/// `p' = v + k t`, `v' = u + w sin(t)`; barrier `p - 1` (relative degree 2).
const DRIFTING: &str = r#"
system = "expr"
name = "drifting"
dt = 0.1
t_f = 2.0
states = ["p", "v"]
controls = ["u"]
parameters = { k = 0.1, w = 0.5 }
f = ["v + k*t", "w*sin(t)"]
g = [["0"], ["1"]]
start = [3.0, 0.0]
bounds = { lo = [-10.0], hi = [10.0] }
reference = ["0"]

[barriers.wall]
b = "p - 1"
gains = [2.0, 3.0]

[[obstacles]]
type = "wall"
"#;

fn drifting() -> super::Compiled<2, 1> {
    let spec: SystemSpec = parse_toml(DRIFTING, "drifting.toml").unwrap();
    compile_typed::<2, 1>(&spec, "drifting.toml").unwrap()
}

#[test]
fn time_varying_drift_integrates_to_its_closed_form() {
    // With u = 0 from (p, v) = (3, 0) at t = 0: v = w (1 - cos t),
    // p = 3 + w (t - sin t) + k t^2 / 2. RK4 with 4 substeps of 0.025 s errs
    // by about w (0.025)^5 / 120 per substep (< 4e-9 over 2 s); a stage
    // evaluated at the wrong time would err by O(w h^2) = 1e-3 per step.
    let c = drifting();
    let (k, w) = (0.1, 0.5);
    let mut x = [3.0, 0.0];
    for step in 0..20 {
        let t = step as f64 * 0.1;
        x = c.plant.system.step(&x, &[0.0], t, 0.1);
        let t = t + 0.1;
        let p = 3.0 + w * (t - t.sin()) + k * t * t / 2.0;
        let v = w * (1.0 - t.cos());
        assert!(
            (x[0] - p).abs() < 1e-8 && (x[1] - v).abs() < 1e-8,
            "t = {t}: {x:?}"
        );
    }
}

#[test]
fn hocbf_row_of_a_time_varying_plant_is_exact_in_t() {
    // psi_0 = p - 1, psi_1 = v + k t + p1 psi_0, and the row
    // u + w sin t + k + p1 (v + k t) + p2 psi_1 >= 0: the `k` term is
    // d(f_p)/dt, which only a chain differentiating f in t contains.
    let c = drifting();
    let (k, w, p1, p2) = (0.1, 0.5, 2.0, 3.0);
    for (x, t) in [([3.0, 0.0], 0.0), ([1.5, -2.0], 1.3), ([7.0, 4.0], 5.0)] {
        let row = c.obstacles[0]
            .row::<_, 2, 1>(&c.plant.system, &x, t)
            .unwrap();
        let psi1 = x[1] + k * t + p1 * (x[0] - 1.0);
        let want = w * t.sin() + k + p1 * (x[1] + k * t) + p2 * psi1;
        assert!((row.row.a[0] - 1.0).abs() < 1e-12, "{:?}", row.row.a);
        assert!((row.row.c - want).abs() < 1e-12, "{} vs {want}", row.row.c);
        assert!((row.psi[1] - psi1).abs() < 1e-12);
    }
    // The compiled field is the entry-by-entry one at any time.
    let sys = &c.plant.system;
    let (x, u, t) = ([1.0, 2.0], [0.7], 2.5);
    let f = sys.drift(&x, t);
    let g = sys.actuation(&x, t);
    let want = [f[0] + g[0][0] * u[0], f[1] + g[1][0] * u[0]];
    assert_eq!(sys.vector_field(&x, &u, t), want);
}
