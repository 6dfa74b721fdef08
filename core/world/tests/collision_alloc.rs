//! Hot paths do not allocate: `is_valid`, `first_collision` (on separated
//! pieces) and `ArmSpace::check_motion`, counted with a global allocator.
//! Only allocations made on the test's own thread count (the harness's
//! threads allocate at will).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use metatamp_plugin_api::SpaceInformation;
use metatamp_world::SeededRng;
use metatamp_world::collision::CollisionChecker;
use metatamp_world::motion::{ArmSpace, random_valid_config};
use metatamp_world::scene::*;
use rand::SeedableRng;

struct Counting;
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Const-initialised: reading it never allocates.
    static COUNT_HERE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNT_HERE.try_with(|c| c.get()).unwrap_or(false) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn validity_checks_do_not_allocate() {
    COUNT_HERE.with(|c| c.set(true));
    let scene = Scene::tabletop(vec![
        SceneObject { name: "cylinder_1".into(), kind: ObjectKind::Cylinder { radius: 0.025, height: 0.15 } },
        SceneObject { name: "bowl_2".into(), kind: ObjectKind::Bowl { radius: 0.08, height: 0.06, thickness: 0.01 } },
    ]);
    let mut checker = CollisionChecker::new(&scene).unwrap();
    let mut rng = SeededRng::seed_from_u64(9);
    let configs: Vec<Vec<f64>> = (0..200).filter_map(|_| random_valid_config(&mut checker, &mut rng)).collect();
    let invalid = vec![-std::f64::consts::FRAC_PI_4, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    // The counter sees allocations (so the zero below means something).
    let probe = ALLOCATIONS.load(Ordering::Relaxed);
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(ALLOCATIONS.load(Ordering::Relaxed) > probe);
    drop(v);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut valid = 0;
    for q in &configs {
        valid += checker.is_valid(q) as usize;
        valid += checker.is_valid(&invalid) as usize;
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(valid, configs.len());
    assert_eq!(after - before, 0, "is_valid allocated");
    let mut space = ArmSpace::new(&mut checker);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for w in configs.windows(2) {
        space.check_motion(&w[0], &w[1]);
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "check_motion allocated");
}
