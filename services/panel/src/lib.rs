//! # panel — what a person at the terminal sees of a running cell
//!
//! The services write their figures per arm into a [`Board`]: the simulator its steps,
//! simulated time, watchdog holds and late periods; the controller the states it answered,
//! the method, the nearest critical point and its activation, stale perception and dropped
//! messages. Writing is a lock of the arm's slot and a few stores: no allocation, nothing
//! on the bus (a status subscriber would be one more receiver on the control path).
//!
//! [`Live`] draws one status line per arm a few times a second while stderr is a terminal,
//! with the log lines printed above them ([`LogOut`] is the log writer that makes room), and
//! [`summary`] says at exit what happened (steps, simulated against wall time, holds, late
//! periods, drops). The lines themselves are made by [`line`], pure functions of two
//! snapshots.

mod board;
pub mod line;
mod live;

pub use board::{ArmFigures, Board, ControlFigures, SimFigures, Slot};
pub use line::summary;
pub use live::{Live, LogOut, REFRESH};
