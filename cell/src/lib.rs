//! # cell — a veer cell's engines
//!
//! What the `veer` command runs beside the services, on the floor above them
//! (ARCHITECTURE.md): [`inprocess`], a scenario's whole cell in this process, deterministic
//! (the simulator, perception and controller cores called directly, as the lockstep
//! services exchange their messages); [`suite`], the randomized suite's pipeline over it
//! (cases drawn, every applicable method run, the outcomes and tables written); and
//! [`process`], the one way the benchmarks, the long run and the system tests start `veer`
//! services as child processes. The command line, its flags and what it prints stay in
//! the `veer` crate.

pub mod inprocess;
pub mod process;
pub mod suite;
