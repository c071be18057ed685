//! After start-up, the plant's and the controller's per-step code does not
//! touch the heap, apart from one thing outside this project: iceoryx2 0.10's
//! `Publisher::loan_uninit` allocates one small shared-state block (an `Arc`
//! of 48 bytes) per sample and frees it when the sample is sent
//! (eclipse-iceoryx/iceoryx2#101; its allocator integration is not in a
//! released version yet). A counting global allocator checks, over 2000 steps
//! of the real loop code (plant and controller in two threads over
//! iceoryx2), that the only allocations are exactly those: one per
//! published sample (three per step), each at most 64 bytes, each freed.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::SeqCst};
use std::sync::{Arc, Barrier};

use npd_nodes::controller::{ControllerLoop, Served};
use npd_nodes::plant::{PlantLoop, StepEnd};
use npd_protocol::RunId;
use npd_protocol::services;
use npd_realtime::rt::mono_ns;

struct Counting;

static MEASURING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static FREES: AtomicU64 = AtomicU64::new(0);
static LARGEST: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if MEASURING.load(SeqCst) {
            ALLOCATIONS.fetch_add(1, SeqCst);
            LARGEST.fetch_max(layout.size() as u64, SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if MEASURING.load(SeqCst) {
            FREES.fetch_add(1, SeqCst);
        }
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if MEASURING.load(SeqCst) {
            ALLOCATIONS.fetch_add(1, SeqCst);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn per_step_heap_use_is_only_iceoryx2s_loan_state() {
    let mut cfg = npd_model::Config::load(&common::config("paper-npd.toml")).unwrap();
    cfg.runtime.mode = npd_model::config::Mode::Lockstep;
    let run = RunId::new(&format!("noalloc{}", std::process::id())).unwrap();
    let warmup = 200u64;
    let measured = 2000u64;
    let ready = Arc::new(Barrier::new(2));
    // The controller keeps its ports until the plant has stopped counting:
    // dropping them allocates (iceoryx2's clean-up), and is not a step.
    let done = Arc::new(Barrier::new(2));

    let controller = {
        let (run, ready, done) = (run.clone(), ready.clone(), done.clone());
        std::thread::spawn(move || {
            let node = services::create_node(&run, "controller").unwrap();
            let mut lp = ControllerLoop::new(&node, &run, &cfg).unwrap();
            ready.wait();
            let never = || false;
            let mut answered = 0u64;
            loop {
                match lp.serve(mono_ns() + 5_000_000_000, &never) {
                    Served::Answered => answered += 1,
                    Served::AnsweredLast => {
                        done.wait();
                        return answered + 1;
                    }
                    other => panic!("controller: {other:?}"),
                }
            }
        })
    };

    let node = services::create_node(&run, "plant").unwrap();
    let mut plant = PlantLoop::new(&node, &run, &cfg, None).unwrap();
    ready.wait();
    while !plant.peers_connected(false) {
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let never = || false;
    let total = warmup + measured;
    for k in 0..total {
        if k == warmup {
            MEASURING.store(true, SeqCst);
        }
        let end = plant.step(k, k + 1 == total, 0, 5_000_000_000, &never);
        assert_eq!(end, StepEnd::Continue);
    }
    MEASURING.store(false, SeqCst);
    done.wait();
    assert_eq!(controller.join().unwrap(), total);
    assert_eq!(plant.summary.deadline_misses, 0);
    assert_eq!(plant.summary.steps_run, total);
    let allocations = ALLOCATIONS.load(SeqCst);
    let frees = FREES.load(SeqCst);
    let largest = LARGEST.load(SeqCst);
    drop(plant);
    drop(node);
    services::remove_run_files(&run).unwrap();
    common::assert_run_left_nothing(run.as_str());
    // Per step: the plant publishes a state and a step report, the
    // controller a torque; nothing else may allocate.
    let publishes = 3 * measured;
    assert_eq!(
        allocations, publishes,
        "{allocations} heap allocations in {measured} steps; iceoryx2's loans account for {publishes}"
    );
    assert!(
        largest <= 64,
        "an allocation of {largest} bytes is not iceoryx2's loan state"
    );
    assert!(
        frees >= allocations - 3,
        "allocations are freed: {frees} of {allocations}"
    );
}
