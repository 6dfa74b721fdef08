//! Which hot calls allocate: none of this crate's own code after the first
//! call with a batch size. Batched products go through `matrixmultiply`, which
//! takes one packing buffer from the allocator per product; that count is
//! pinned here too, so that a change in it is noticed.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use metatamp_plugin_api::{AdamConfig, NetSpec, SpecializerBackend};
use metatamp_specializer_native::NativeBackend;

struct Counting;

thread_local! {
    // Only this test's thread is counted (the harness's threads allocate too).
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations(f: impl FnOnce()) -> u64 {
    let before = ALLOCS.with(Cell::get);
    f();
    ALLOCS.with(Cell::get) - before
}

#[test]
fn hot_calls_allocate_only_inside_matrix_products() {
    let spec = NetSpec::paper(60, 5);
    let layers = spec.hidden.len() as u64 + 1;
    let mut b = NativeBackend::new();
    let net = b.add_network(&spec, 1).unwrap();
    let x = vec![0.25; 32 * 60];
    let g = vec![0.5; 32 * 5];
    let (mut y1, mut y32) = (vec![0.0; 5], vec![0.0; 32 * 5]);
    let adam = AdamConfig::default();
    // Warm-up: the workspace grows to batch 32 once.
    b.forward(net, &x, 32, &mut y32).unwrap();
    b.backward(net, &g).unwrap();

    assert_eq!(allocations(|| b.forward(net, &x[..60], 1, &mut y1).unwrap()), 0);
    assert_eq!(allocations(|| b.step(&[net], &adam).unwrap()), 0);
    assert_eq!(allocations(|| b.zero_grad()), 0);
    // One packing buffer per product: forward has one per layer; backward one
    // per layer for the weight gradient and one per layer but the first for
    // the input gradient.
    assert_eq!(allocations(|| b.forward(net, &x, 32, &mut y32).unwrap()), layers);
    assert_eq!(allocations(|| b.backward(net, &g).unwrap()), 2 * layers - 1);
    // A smaller batch reuses the workspace.
    assert_eq!(allocations(|| b.forward(net, &x[..8 * 60], 8, &mut y32[..8 * 5]).unwrap()), layers);
}
