//! The stand-in for a Crazyflie: the quadrotor model (the paper's 1a–1f) tracked by the
//! sliding-mode controller (15–18), used when no hardware is present.
