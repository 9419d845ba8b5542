//! Live teleop runtime (design.md §13). In: an XR body+hand stream over UDP (SMPL-24 body
//! joints and OpenXR 26-joint hands per packet, [`protocol`], docs/teleop-protocol.md),
//! a robot profile and a command source (the plant crate's controller: body tracker +
//! hand retargeter + gated residual, [`live_control`]). Out: 50 Hz safe joint position
//! targets to a MuJoCo plant or a UDP command stream ([`command_stream`]; the robot's
//! state comes back over the same link, [`state_stream`]), with per-tick latency and
//! fault counters.
//!
//! Pieces: packet codec ([`protocol`]), XR <-> canonical frames ([`convert`]), the
//! ~180 ms receive buffer that supplies the 9-frame future ([`buffer`]), the link
//! monitor that fades residual authority and triggers the safe hold ([`link`]), the
//! safety filter ([`safety`]), the loop ([`runtime`]) with its engage / disengage /
//! e-stop state, the links' authentication and replay protection ([`auth`]), and clip
//! replay as a stand-in headset with seeded loss and jitter ([`replay`]).

pub mod auth;
pub mod buffer;
pub mod command_stream;
pub mod config;
pub mod convert;
pub mod latency;
pub mod link;
pub mod live_control;
pub mod protocol;
pub mod replay;
pub mod runtime;
pub mod safety;
pub mod setup;
pub mod state_stream;

pub use auth::{Authentication, KeyProblem, LinkKey, LinkKeyError};
pub use buffer::{BufferConfig, ReceiveBuffer, CONTROL_DT, WINDOW_FUTURE, WINDOW_LEN, WINDOW_PAST};
pub use command_stream::{CommandOut, CommandSender};
pub use config::{ConfigError, ConfigProblem, TeleopConfig};
pub use convert::{CanonicalToXr, XrToCanonical};
pub use link::{LinkConfig, LinkMonitor, LinkState};
pub use live_control::{ControlledSource, SimSink};
pub use protocol::{decode, encode, DecodeError, OperatorMode, XrPacket};
pub use replay::{replay, ReplayControl, ReplayError, ReplayOptions, ReplayPlan, ReplayReport};
pub use runtime::{BindError, CommandSink, CommandSource, EngageRequest, Engagement, LocalControl, Runtime, RuntimeReport, TickClock};
pub use safety::{SafetyConfig, SafetyError, SafetyFilter};
pub use setup::{LiveOptions, LiveSetup, LiveSetupError};
pub use state_stream::RobotLink;
