//! Fault injection for the tests of failure paths: a test arms one step of a commit on its own
//! thread, and that step then fails as if out of memory, or panics, once. The steps sit on
//! the editing paths only (never the trace path) and cost one thread-local read each.

use std::cell::Cell;

use crate::error::{Error, Result};

/// What an armed step does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// Fails with `Status::OutOfMemory`.
    OutOfMemory,
    /// Panics.
    Panic,
}

/// Every step a test can arm, in the order a commit reaches them.
pub const STEPS: &[&str] = &[
    "end_object:build",
    "end_object:store",
    "end_frame:versions",
    "end_frame:version",
    "end_frame:instances",
    "end_frame:top_level",
    "end_frame:publish",
    "async_rebuild",
];

thread_local! {
    static ARMED: Cell<Option<(&'static str, Fault)>> = const { Cell::new(None) };
}

/// Arms `step` (one of [`STEPS`]) on this thread: the next time this thread reaches it, it
/// fails with `fault`, and the step disarms itself. (`async_rebuild` fails the next background
/// rebuild this thread's `rta_end_frame` starts, on the background thread.)
pub fn arm(step: &'static str, fault: Fault) {
    assert!(STEPS.contains(&step), "unknown step {step}");
    ARMED.with(|a| a.set(Some((step, fault))));
}

/// Disarms whatever is armed on this thread; whether a step was still armed (not reached).
pub fn disarm() -> bool {
    ARMED.with(|a| a.take()).is_some()
}

fn armed() -> Option<(&'static str, Fault)> {
    ARMED.with(|a| a.get())
}

/// `step`'s fault if it is armed on this thread, disarmed here, to hand to work that runs on
/// other threads ([`reach_with`]).
pub(crate) fn take(step: &'static str) -> Option<(&'static str, Fault)> {
    let armed = armed().filter(|a| a.0 == step);
    if armed.is_some() {
        disarm();
    }
    armed
}

/// Step `step`: fails as armed, if it is (then disarms it).
#[inline]
pub(crate) fn reach(step: &'static str) -> Result<()> {
    let Some(armed) = armed().filter(|&(s, _)| s == step) else {
        return Ok(());
    };
    disarm();
    fire(armed)
}

/// `reach` on a thread other than the one that armed: `armed` was taken there ([`take`]).
#[inline]
pub(crate) fn reach_with(armed: Option<(&'static str, Fault)>, step: &'static str) -> Result<()> {
    match armed {
        Some(a) if a.0 == step => fire(a),
        _ => Ok(()),
    }
}

fn fire((step, fault): (&'static str, Fault)) -> Result<()> {
    match fault {
        Fault::OutOfMemory => Err(Error::out_of_memory(format!(
            "allocation failed (injected at {step})"
        ))),
        Fault::Panic => panic!("injected panic at {step}"),
    }
}
