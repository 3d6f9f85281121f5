//! The unicycle robot among disk obstacles (paper §V-A, Tables I–II,
//! Figs. 4–7), as an instance of the generic core.
//!
//! - [`dynamics`]: the unicycle and its exact zero-order-hold step;
//! - [`rows`]: the closed-form disk HOCBF, speed CBFs, CLFs, detour tie-break;
//! - [`features`]: the feature maps of the learned constraint and its closed-form row;
//! - [`plant`]: the robot's CBF–CLF–QP as a [`crate::core::plant::Plant`];
//! - [`sensor`]: the sector sensor;
//! - [`scenario`]: the scenario file (`robot-regular`, `robot-irregular`);
//! - [`learning`]: sampling around an obstacle type, a
//!   [`crate::learn::LearningProblem`];
//! - [`run`]: closed-loop runs of a scenario;
//! - [`figures`]: maps, controls and training scatters (paper Figs. 4–7);
//! - [`montecarlo`]: random maps against baseline controllers;
//! - [`paper`]: its experiments of `feasible reproduce` (Tables I–II, Figs. 4–7).
//! - [`system`]: its row of the registry ([`crate::scenario::SystemScenario`]):
//!   `simulate` into a folder, the random-map study.

pub mod dynamics;
pub mod features;
pub mod figures;
pub mod learning;
pub mod model;
pub mod montecarlo;
pub mod obstacle;
pub mod paper;
pub mod plant;
pub mod rows;
pub mod run;
pub mod scenario;
pub mod sensor;
pub mod system;

pub use dynamics::{RobotControl, RobotState, Unicycle, unicycle_exact_step};
pub use features::{POLAR_LENGTH_SCALE, RobotFeatures, learned_row, learned_rows};
pub use learning::RobotLearning;
pub use obstacle::RobotObstacle;
pub use plant::{ControllerSettings, Gains, RobotLimits, RobotPlant};
pub use rows::{ActiveDisk, ClfRows, braking_row, circle_row, detour_heading, speed_rows};
pub use run::{
    RobotRun, RunSpec, TypeConstraint, simulate, simulate_with_settings, trajectory_csv,
};
pub use scenario::Scenario;
