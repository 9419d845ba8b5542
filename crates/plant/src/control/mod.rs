//! The control stack: one 50 Hz control tick, the same type offline (evaluation,
//! training) and live (teleop).
//!
//! In: the robot's state ([`RobotState`]), a reference window ([`ReferenceWindow`]: the
//! frame to command and up to nine buffered future frames, with the hand command and
//! action gate the frozen generators made of the human reference), and optionally the
//! residual policy's raw heads. Out: the merged commands — normalized body action ã^B,
//! hand targets q̃^H — and the body/hand joint position targets the actuators receive.
//!
//! ```text
//! reference window ─► action gate m^M, m^L ─┐
//!        │                                   │
//!        ├─► BodyTracker ─► a^B ─────────────┼─► merge ─► PD targets ─► plant (offline)
//!        ├─► hand retargeter ─► q^H ─────────┤              │            or safety ─► robot (live)
//!        └─► residual observation ─► policy ─► u^B, u^H ────┘
//! ```
//!
//! Offline the window is a view into a clip's precomputed reference ([`ClipWindow`]);
//! live it is the ring the live reference builder (`crate::live::LiveReference`) fills
//! tick by tick. The plant's actuation ([`actuation`]) is shared the same way, and so is
//! the command rate limit ([`command_rate`]): offline in the actuation step, live in the
//! safety filter.

pub mod actuation;
pub mod command_rate;
pub mod controller;
pub mod learned_tracker;
pub mod observation;
pub mod state;
pub mod tracker;
pub mod tracker_observation;
pub mod window;

pub use actuation::{actuate, hold_placed_pose, Anchor, HandCouplings};
pub use command_rate::{rate_limited, CommandRateLimit, DEFAULT_RATE_RAD_PER_S};
pub use controller::{Controller, ControllerState, PolicySizeError, ResidualPolicy};
pub use learned_tracker::LearnedTracker;
pub use state::RobotState;
pub use tracker::{BodyTracker, ReferenceTracker, TrackerInfo};
pub use tracker_observation::{InterfaceProblem, Term as TrackerTerm, TrackerInterfaceError, TrackerObservation};
pub use window::{ClipWindow, ReferenceFrame, ReferenceWindow, HORIZON};
