//! The per-thread last-error storage does not grow with the number of threads that ever
//! called (issue 11): a host that runs each task on a new thread must not leak. 10,000
//! short-lived threads each fail through one shared context and without a context, read both
//! messages, and exit; the heap bytes live before and after must be the same, give or take the
//! map's capacity for the threads alive at once.
//!
//! Heap bytes are counted by a global allocator, over the whole process: one test function, so
//! that no other test runs meanwhile. Threads are joined one by one before counting, which
//! waits for their thread-local destructors (where a thread's messages are dropped).

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::ffi::CStr;
use std::ptr::null;
use std::sync::atomic::{AtomicIsize, Ordering};

use common::*;
use rtanim::ffi::*;

struct Live;

static LIVE: AtomicIsize = AtomicIsize::new(0);

unsafe impl GlobalAlloc for Live {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(l) };
        if !p.is_null() {
            LIVE.fetch_add(l.size() as isize, Ordering::Relaxed);
        }
        p
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(l) };
        if !p.is_null() {
            LIVE.fetch_add(l.size() as isize, Ordering::Relaxed);
        }
        p
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        let q = unsafe { System.realloc(p, l, new) };
        if !q.is_null() {
            LIVE.fetch_add(new as isize - l.size() as isize, Ordering::Relaxed);
        }
        q
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size() as isize, Ordering::Relaxed);
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static LIVE_BYTES: Live = Live;

const THREADS: usize = 10_000;
/// Threads alive at once.
const WAVE: usize = 16;

fn message(ctx: *const RtaContext) -> (*const std::ffi::c_char, String) {
    let p = unsafe { rta_last_error(ctx) };
    assert!(!p.is_null());
    (
        p,
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned(),
    )
}

/// Threads `from..to`, `WAVE` at a time: each fails through `ctx` with an id of its own and
/// with a NULL context, and checks that it reads its own messages, unchanged by the other.
fn run_threads(ctx: &RtaContext, from: usize, to: usize) {
    for wave in (from..to).step_by(WAVE) {
        std::thread::scope(|s| {
            let threads: Vec<_> = (wave..(wave + WAVE).min(to))
                .map(|t| {
                    // `&RtaContext` crosses threads: the context is `Sync`.
                    s.spawn(move || {
                        // The entry points take `*mut` for editing calls but only ever
                        // make a shared reference of it.
                        let ctx = ctx as *const RtaContext as *mut RtaContext;
                        assert_eq!(message(ctx).1, "", "thread {t} sees another's message");
                        let id = 1_000_000 + t as u32;
                        let st = unsafe { rta_remove_instance(ctx, id) };
                        assert_eq!(st, RtaStatus::RTA_ERROR_UNKNOWN_ID);
                        let (p, m) = message(ctx);
                        assert!(m.contains(&id.to_string()), "thread {t}: {m:?}");
                        let st = unsafe { rta_end_frame(std::ptr::null_mut()) };
                        assert_eq!(st, RtaStatus::RTA_ERROR_INVALID_ARGUMENT);
                        let (_, none) = message(null());
                        assert!(none.contains("NULL"), "thread {t}: {none:?}");
                        assert_eq!(message(ctx), (p, m), "thread {t}");
                    })
                })
                .collect();
            // Joined one by one, which waits for each thread's exit, its thread-local
            // destructors included (the end of the scope waits only for the closures).
            for th in threads {
                th.join().unwrap();
            }
        });
    }
}

#[test]
fn last_error_storage_does_not_grow_with_threads() {
    let ctx = Ctx::new(1);
    // SAFETY: live until `ctx` drops, after every thread below has been joined.
    let c: &RtaContext = unsafe { &*ctx.0 };
    // This thread's message must survive all the others coming and going.
    assert_eq!(
        unsafe { rta_remove_instance(ctx.0, 7) },
        RtaStatus::RTA_ERROR_UNKNOWN_ID
    );
    let mine = message(ctx.0);
    // Warm up: whatever the first threads set up once (and the map's capacity for a wave).
    run_threads(c, 0, 4 * WAVE);
    let before = LIVE.load(Ordering::SeqCst);
    run_threads(c, 4 * WAVE, THREADS);
    let after = LIVE.load(Ordering::SeqCst);
    assert_eq!(message(ctx.0), mine, "this thread's message changed");
    let grown = after - before;
    println!("heap bytes live: {before} before, {after} after");
    // A message per thread that ever failed would be tens of bytes each: hundreds of KB here.
    assert!(
        grown < 4096,
        "{grown} more heap bytes live after {} more threads each left a message",
        THREADS - 4 * WAVE
    );
    drop(ctx);
    contexts_freed_before_the_threads_that_failed_through_them();
}

/// A thread that outlives the contexts it failed through: their messages go with them, and its
/// exit finds nothing to remove. (Called by the test above: a test of its own would allocate
/// during that one's count.)
fn contexts_freed_before_the_threads_that_failed_through_them() {
    std::thread::spawn(|| {
        for k in 0..3u32 {
            let ctx = Ctx::new(1);
            let st = unsafe { rta_remove_instance(ctx.0, 100 + k) };
            assert_eq!(st, RtaStatus::RTA_ERROR_UNKNOWN_ID);
            assert!(message(ctx.0).1.contains(&(100 + k).to_string()));
            drop(ctx);
        }
        // And one still alive when the thread exits, freed after.
        let ctx = Ctx::new(1);
        let st = unsafe { rta_remove_instance(ctx.0, 5) };
        assert_eq!(st, RtaStatus::RTA_ERROR_UNKNOWN_ID);
        ctx
    })
    .join()
    .map(|ctx| assert_eq!(message(ctx.0).1, "", "another thread's message"))
    .unwrap();
}
