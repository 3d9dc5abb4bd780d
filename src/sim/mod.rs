//! The stand-in for a Crazyflie: the quadrotor model (the paper's 1a–1f) tracked by the
//! sliding-mode controller (15–18), used when no hardware is present.

pub mod crazyflie;
pub mod params;
pub mod quadrotor;
pub mod reference;
pub mod smc;
pub mod track;
