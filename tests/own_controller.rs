//! Using a learned constraint in one's own controller (README "Use the learned
//! constraint in your own controller"): the rows `learned_rows_at` builds from a
//! model file are `dH/dt + p_H H` along the robot's dynamics, checked by a
//! central difference of `H` along the exact step, for the default model of
//! each robot scenario.

use feasible::api::Model;
use feasible::core::learned::MAX_FEATURES;
use feasible::systems::unicycle::model::{learned_rows_at, model_features};
use feasible::systems::unicycle::obstacle::RobotObstacle;
use feasible::systems::unicycle::scenario::ObstacleType;
use feasible::systems::unicycle::scenario::type_disks_at;
use feasible::systems::unicycle::unicycle_exact_step;

#[test]
fn rows_from_a_model_file_are_the_time_derivative_of_h() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = feasible::api::load("robot-regular").unwrap();
    let trained = scenario.train(None, 3, None, &|_, _, _| {}).unwrap();
    let path = dir.path().join("regular.json");
    trained.model.save(&path).unwrap();
    let loaded = Model::load(path.to_str().unwrap()).unwrap();
    let model = loaded.file::<ObstacleType>().expect("a robot model");
    let at = [32.0, 25.0];
    let obstacle = RobotObstacle::new(at, type_disks_at(&model.obstacle_type, at), 0);
    let features = model_features(model);
    let d = features.dim();
    for (state, u) in [
        ([20.0, 30.0, 0.3, 1.5], [0.1, -0.2]),
        ([41.0, 20.0, 2.5, 0.7], [-0.2, 0.5]),
        ([30.0, 12.0, -1.2, 2.0], [0.05, 0.0]),
    ] {
        let rows = learned_rows_at(model, at, &state);
        assert_eq!(rows.len(), model.surfaces.len());
        for ((row, h), surface) in rows.iter().zip(&model.surfaces) {
            let h_at = |s: &[f64; 4]| {
                let mut z = [0.0; MAX_FEATURES];
                features.features(s, &obstacle, &mut z[..d]);
                surface.quadratic.value(&z[..d])
            };
            assert!((h_at(&state) - h).abs() < 1e-12);
            let eps = 1e-5;
            let dh_dt = (h_at(&unicycle_exact_step(&state, &u, eps))
                - h_at(&unicycle_exact_step(&state, &u, -eps)))
                / (2.0 * eps);
            let expected = dh_dt + surface.p_h * h;
            let got = row.a[0] * u[0] + row.a[1] * u[1] + row.c;
            assert!(
                (got - expected).abs() < 1e-6 * (1.0 + expected.abs()),
                "{got} vs {expected}"
            );
        }
    }
}
