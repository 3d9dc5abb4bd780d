//! The supervisor: crazyflie-firmware's `supervisor.c` and `supervisor_state_machine.c`,
//! the state machine that decides whether the motors may run.
//!
//! Each update (25 Hz, `RATE_SUPERVISOR`) gathers condition bits (armed, flying, commander
//! watchdog warning after 500 ms and timeout after 2000 ms without a new setpoint, emergency
//! stop) and takes the first matching transition of the current state, exactly as the
//! firmware's transition tables list them. Entering "exception, free fall" leads to
//! "locked", which nothing leaves until reboot. Not modelled: the tumble and crash checks
//! (the stand-in's floor keeps it upright) and the preflight and landing timeouts.

/// `COMMANDER_WDT_TIMEOUT_STABILIZE`.
pub const WDT_TIMEOUT_STABILIZE_MS: u64 = 500;
/// `COMMANDER_WDT_TIMEOUT_SHUTDOWN`.
pub const WDT_TIMEOUT_SHUTDOWN_MS: u64 = 2000;
/// `DEFAULT_EMERGENCY_STOP_WATCHDOG_TIMEOUT`.
pub const EMERGENCY_STOP_WATCHDOG_TIMEOUT_MS: u64 = 1000;
/// `IS_FLYING_HYSTERESIS_THRESHOLD`: low thrust this long before "not flying".
pub const IS_FLYING_HYSTERESIS_MS: u64 = 2000;
/// The supervisor runs every this many 1 kHz ticks (`RATE_SUPERVISOR` = 25 Hz).
pub const UPDATE_EVERY_MS: u64 = 40;

/// The supervisor's states (`supervisorState_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SupervisorState {
    NotInitialized,
    PreFlightChecksNotPassed,
    PreFlightChecksPassed,
    ReadyToFly,
    Flying,
    Landed,
    Reset,
    WarningLevelOut,
    ExceptionFreeFall,
    Locked,
}

/// The condition bits one update is decided on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Conditions {
    pub armed: bool,
    pub is_flying: bool,
    pub commander_wdt_warning: bool,
    pub commander_wdt_timeout: bool,
    pub emergency_stop: bool,
}

#[derive(Debug, Clone)]
pub struct Supervisor {
    state: SupervisorState,
    armed: bool,
    auto_arming: bool,
}

impl Supervisor {
    /// `auto_arming`: the Crazyflie 2.0/2.1 arm themselves; the 2.1 Brushless and Bolt are
    /// built with `CONFIG_MOTORS_REQUIRE_ARMING` and must be armed.
    pub fn new(auto_arming: bool) -> Self {
        Self {
            state: SupervisorState::NotInitialized,
            armed: false,
            auto_arming,
        }
    }

    pub fn state(&self) -> SupervisorState {
        self.state
    }

    pub fn is_armed(&self) -> bool {
        self.armed
    }

    pub fn auto_arming(&self) -> bool {
        self.auto_arming
    }

    /// `supervisorCanArm`.
    pub fn can_arm(&self) -> bool {
        self.state == SupervisorState::PreFlightChecksPassed
    }

    pub fn is_locked(&self) -> bool {
        self.state == SupervisorState::Locked
    }

    /// `supervisorAreMotorsAllowedToRun`.
    pub fn motors_allowed(&self) -> bool {
        use SupervisorState::*;
        matches!(self.state, ReadyToFly | Flying | WarningLevelOut | Landed)
    }

    /// The "is flying" the bitfield reports: flying or leveling out.
    pub fn is_flying(&self) -> bool {
        matches!(
            self.state,
            SupervisorState::Flying | SupervisorState::WarningLevelOut
        )
    }

    /// `supervisorRequestArming`: returns whether the request succeeded.
    pub fn request_arming(&mut self, arm: bool) -> bool {
        if arm == self.armed {
            return true;
        }
        if arm && !self.can_arm() {
            return false;
        }
        self.armed = arm;
        true
    }

    /// One update: the transition the conditions call for, and its post-transition actions.
    pub fn update(&mut self, mut c: Conditions) {
        c.armed = self.armed;
        let next = transition(self.state, &c);
        if next != self.state {
            self.state = next;
            use SupervisorState::*;
            if !matches!(next, ReadyToFly | Flying | WarningLevelOut | Landed) {
                self.armed = false;
            }
            if self.auto_arming && next == PreFlightChecksPassed {
                self.armed = true;
            }
        }
    }
}

/// The transition tables of `supervisor_state_machine.c`, first match wins.
fn transition(state: SupervisorState, c: &Conditions) -> SupervisorState {
    use SupervisorState::*;
    match state {
        NotInitialized => PreFlightChecksNotPassed,
        PreFlightChecksNotPassed => {
            if c.emergency_stop {
                ExceptionFreeFall
            } else {
                PreFlightChecksPassed
            }
        }
        PreFlightChecksPassed => {
            if c.emergency_stop {
                ExceptionFreeFall
            } else if c.armed {
                ReadyToFly
            } else {
                state
            }
        }
        ReadyToFly => {
            if c.emergency_stop {
                ExceptionFreeFall
            } else if !c.armed {
                PreFlightChecksNotPassed
            } else if c.is_flying {
                Flying
            } else {
                state
            }
        }
        Flying => {
            if c.commander_wdt_timeout || c.emergency_stop || !c.armed {
                ExceptionFreeFall
            } else if c.commander_wdt_warning {
                WarningLevelOut
            } else if !c.is_flying {
                Landed
            } else {
                state
            }
        }
        Landed => Reset,
        Reset => PreFlightChecksNotPassed,
        WarningLevelOut => {
            if c.commander_wdt_timeout || c.emergency_stop || !c.armed {
                ExceptionFreeFall
            } else if !c.commander_wdt_warning && !c.commander_wdt_timeout {
                Flying
            } else {
                state
            }
        }
        ExceptionFreeFall | Locked => Locked,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boot(auto: bool) -> Supervisor {
        let mut s = Supervisor::new(auto);
        for _ in 0..4 {
            s.update(Conditions::default());
        }
        s
    }

    #[test]
    fn auto_arming_reaches_ready_to_fly() {
        assert_eq!(boot(true).state(), SupervisorState::ReadyToFly);
        let mut s = boot(false);
        assert_eq!(s.state(), SupervisorState::PreFlightChecksPassed);
        assert!(s.request_arming(true));
        s.update(Conditions::default());
        assert_eq!(s.state(), SupervisorState::ReadyToFly);
    }

    #[test]
    fn locked_is_forever() {
        let mut s = boot(true);
        s.update(Conditions {
            emergency_stop: true,
            ..Conditions::default()
        });
        for _ in 0..10 {
            s.update(Conditions::default());
        }
        assert!(s.is_locked());
        assert!(!s.request_arming(true));
    }
}
