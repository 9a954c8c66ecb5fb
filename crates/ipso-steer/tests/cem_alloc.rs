//! A counting allocator shows that IPSO's search allocates nothing per candidate: a replan
//! whose CEM population is 40 makes exactly as many allocations as one whose population is 8
//! (the same recorded state, generator and policy draws; one thread, buffers warmed up), on
//! the maze and on PushT. One test in this binary, so no other test's allocations are counted.

mod common;

use common::recorded::{decide, ipso, states};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is passed to the system allocator unchanged; only a counter is added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations of one planned replan of `task` with CEM population `population`.
fn allocations(task: &str, population: usize, iterations: usize) -> usize {
    let s = &states(task, 1)[0];
    let mut ctrl = ipso(task, s, |c| {
        c.cem.population = population;
        c.cem.elites = 4;
        c.cem.iterations = iterations;
    });
    // Warm up: the network's per-thread buffers grow to the largest batch once.
    let warm = decide(ctrl.as_mut(), s, 7);
    assert!(warm.planned, "the recorded state makes IPSO plan");
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let d = decide(ctrl.as_mut(), s, 7);
    let n = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert!(d.planned);
    n
}

#[test]
fn a_cem_iteration_allocates_nothing_per_candidate() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        for task in ["maze", "pusht"] {
            // Warm up at the largest population first, so neither count includes growth.
            allocations(task, 40, 2);
            let small = allocations(task, 8, 2);
            let large = allocations(task, 40, 2);
            assert_eq!(
                small, large,
                "{task}: {small} allocations with 8 candidates, {large} with 40"
            );
            // And the counter is live: an extra iteration costs its fixed allocations.
            let more = allocations(task, 8, 3);
            assert!(more > small, "{task}: {more} vs {small}");
        }
    });
}
