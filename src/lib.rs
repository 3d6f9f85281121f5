//! feasible
pub mod barrier;
pub mod controller;
pub mod driving;
pub mod figures;
pub mod hocbf;
pub mod io;
pub mod label;
pub mod lp2d;
pub mod model;
pub mod plot;
pub mod qp;
pub mod scenario;
pub mod sensor;
pub mod learn;
pub mod sim;
pub mod svm;
pub mod system;
