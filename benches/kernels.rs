//! Criterion benchmarks of the hot kernels: disk row, exact step, full CBF-QP
//! (rows built and solved), one label at horizon 1 and 60.
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use feasible::barrier::circle_row;
use feasible::label::LabelSetting;
use feasible::scenario::Scenario;
use feasible::system::unicycle_exact_step;

fn kernels(c: &mut Criterion) {
    let scenario = match Scenario::load("robot-regular") {
        Ok(s) => s,
        Err(e) => panic!("built-in scenario: {e}"),
    };
    let setting = match LabelSetting::from_scenario(&scenario, Some(1)) {
        Ok(s) => s,
        Err(e) => panic!("label setting: {e}"),
    };
    let states = setting.sample_many(1024, setting.band, 3);
    let world: Vec<[f64; 4]> = states.iter().map(|z| setting.world_state(z)).collect();
    let mut k = 0usize;
    c.bench_function("circle_row", |b| {
        b.iter(|| {
            k = (k + 1) % world.len();
            black_box(circle_row(&world[k], [20.0, 35.0], 7.0, 2.0, 0.5))
        })
    });
    c.bench_function("exact_step", |b| {
        b.iter(|| {
            k = (k + 1) % world.len();
            black_box(unicycle_exact_step(&world[k], &[0.1, -0.2], 0.1))
        })
    });
    let mut ctl = setting.controller();
    c.bench_function("robot_qp_rows_and_solve", |b| {
        b.iter(|| {
            k = (k + 1) % world.len();
            black_box(ctl.solve(&world[k], setting.destination, &setting.disks, &[]))
        })
    });
    c.bench_function("label_horizon_1", |b| {
        b.iter(|| {
            k = (k + 1) % states.len();
            black_box(setting.label(&mut ctl, &states[k]))
        })
    });
    let mut long = setting.clone();
    long.horizon = 60;
    c.bench_function("label_horizon_60", |b| {
        b.iter(|| {
            k = (k + 1) % states.len();
            black_box(long.label(&mut ctl, &states[k]))
        })
    });
}

criterion_group!(benches, kernels);
criterion_main!(benches);
