//! Autonomous driving with a moving unsafe set (paper §V-B "Autonomous
//! Driving", Fig. "av"; `docs/method.md`, sections 7–9), as an instance of the
//! generic core.
//!
//! - The ego car is the unicycle of [`crate::systems::unicycle`] with `vmax = 28`.
//! - [`rows`]: the other car's moving disk and the road edges as
//!   relative-degree-2 HOCBFs in closed form (checked against the automatic rows).
//! - [`plant`]: the QP (lane and speed CLFs, learned rows each relaxed while
//!   their own `H_k < 0`) and the 5 features of the moving type.
//! - [`scenario`]: the scenario file (`scenarios/overtaking.toml` documents
//!   every choice and measurement).
//! - [`learning`]: sampled situations, labels, the model file.
//! - [`run`]: the closed loop, its report and figures.
//! - [`paper`]: its experiment of `feasible reproduce` (Fig. 8).
//! - [`system`]: its row of the registry ([`crate::scenario::SystemScenario`]).

pub mod features;
pub mod learning;
pub mod paper;
pub mod plant;
pub mod rows;
pub mod run;
pub mod scenario;
pub mod system;

pub use features::{CAR_FEATURE_NAMES, CAR_POLAR_NAMES, CarFeatures, MovingDisk};
pub use learning::{CarLearning, CarModel, CarType, car_model_file, load_car_model};
pub use plant::CarPlant;
pub use rows::{ConstantVelocity, Motion, ObstacleState, edge_rows, moving_disk_row};
pub use run::{OvertakingReport, run_overtaking, simulate_overtaking};
pub use scenario::DrivingScenario;
