//! relnav: target-relative localization for multirotors from UWB ranging,
//! fused with IMU, optical flow, rangefinder, barometer and magnetometer, and
//! with the target's orientation received over the UWB link.
//!
//! This crate is the engine: no file I/O, no Python, no allocation per event.
//! It implements the system of Nguyen, Zaini, Wang, Guo, Xie, "Robust
//! Target-relative Localization with Ultra-Wideband Ranging and
//! Communication", ICRA 2018 ("the paper"); equation numbers refer to it.
//!
//! Frames (one convention everywhere): `w` world, inertial, z up; `b` MAV
//! body, x forward, y left, z up; `t` target body. Names carry their frames:
//! `q_wb` rotates body vectors into w, `p_tb_w` is the MAV's position relative
//! to the target expressed in w. Quaternions are Hamilton and, wherever they
//! cross an interface (event, estimate row), stored **w-first**.
//!
//! The data path: [`fusion::Engine`] takes [`event::Event`]s in any order
//! within its lag window, sorts them, and fuses each at its own timestamp
//! through the error-state EKF of [`filter`] with the measurement models of
//! [`models`].
//!
//! `no_std`: with its default `std` feature off, the crate needs only
//! `core` and `alloc` (float maths from libm), for a flight computer's
//! firmware. Its code uses `core::`/`alloc::` paths throughout; a module
//! calling float methods imports `num_traits::Float` when `std` is off.
//! The one difference is where the χ² gate thresholds come from
//! ([`gating::chi2_threshold`]).
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]
#![forbid(unsafe_code)]

extern crate alloc;

pub mod adapt;
pub mod batch;
pub mod config;
pub mod event;
pub mod filter;
pub mod fusion;
pub mod gating;
pub mod init;
pub mod mapping;
pub mod math;
pub mod metrics;
pub mod models;
pub mod rig;
pub mod smoother;
pub mod state;
pub mod state_helper;

pub use config::{Config, ConfigError};
pub use event::{Event, Measurement, Sensor};
pub use fusion::{
    Counters, Engine, EstimateRow, IntegrityCounters, SensorCounters, ESTIMATE_COLUMNS,
};
