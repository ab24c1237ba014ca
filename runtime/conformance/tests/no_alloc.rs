//! Zero allocations during `Policy::new` and 10,000 steps, counted by a global allocator.
//! Its own test binary with one test, so nothing else allocates on the counted thread.
mod support;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use runtime::actions::ActionConfig;
use runtime::{Policy, FRAME_BYTES};

struct Counting;

thread_local! {
    // const-initialised: reading it never allocates.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            COUNT.with(|n| n.set(n.get() + 1));
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            COUNT.with(|n| n.set(n.get() + 1));
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn counted<T>(f: impl FnOnce() -> T) -> (T, u64) {
    COUNT.with(|n| n.set(0));
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, COUNT.with(|n| n.get()))
}

#[test]
fn new_and_ten_thousand_steps_allocate_nothing() {
    // The counter works: a Vec counts.
    let (_, n) = counted(|| vec![1u8; 10]);
    assert_eq!(n, 1);

    let file = support::testgraph::tiny(ActionConfig::Dyn10, 1);
    let mut arena = vec![0u8; Policy::arena_bytes(&file).unwrap()];
    let frames: Vec<[u8; FRAME_BYTES]> = (0..4u8)
        .map(|i| [i.wrapping_mul(61); FRAME_BYTES])
        .collect();
    let scalars = [0.1, f32::NAN, -0.3, f32::INFINITY, 0.0];
    let (sum, n) = counted(|| {
        let mut p = Policy::new(&file, &mut arena).unwrap();
        let mut sum = 0u64;
        for i in 0..10_000 {
            if i % 500 == 0 {
                p.reset();
            }
            sum += p.step(&frames[i % 4], &scalars).action as u64;
        }
        sum
    });
    assert_eq!(n, 0, "allocations during new + 10,000 steps");
    // Use the result, so the steps cannot be optimised away.
    std::hint::black_box(sum);
}
